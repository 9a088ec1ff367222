//! Integration tests: the `nbuv` binary end to end.

mod util;

mod render_cli;
mod render_full_cli;
mod sim_rig;

mod bad_values;
mod board_loss;
mod calibrate_cli;
mod calibrate_rig;
mod frames;
mod layers;
mod mixed_rig_cli;
mod report;
mod scan;
mod scan_cli;
mod scan_multiple;
mod simulate;
mod texture_cli;
mod two_boards;
