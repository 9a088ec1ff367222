//! Integration tests: the `nbuv` binary end to end.

mod util;

mod render_cli;
mod simulate;
