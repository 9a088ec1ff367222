//! What more than one command needs: the Ctrl-C flag.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// The Ctrl-C flag: set by the first Ctrl-C, which makes every wait of the
/// plotter abort and stop safely (feed hold, then reset; LED off).
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let f = Arc::new(AtomicBool::new(false));
        let g = f.clone();
        if let Err(e) = ctrlc::set_handler(move || {
            eprintln!("\ninterrupted: stopping safely ...");
            g.store(true, Ordering::SeqCst);
        }) {
            eprintln!("warning: no Ctrl-C handler ({e})");
        }
        f
    })
    .clone()
}
