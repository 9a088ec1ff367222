//! The run's warnings: each goes to the log (`tracing`, stderr and
//! `nbuv.log`) and to the run's report. A run collects them with
//! [`collect`] on its thread; [`so_far`] returns what it collected.

use std::cell::RefCell;

thread_local! {
    static SINK: RefCell<Option<Vec<String>>> = const { RefCell::new(None) };
}

/// Log `message` as a warning and keep it for the report of the run
/// collecting on this thread (if any).
pub fn warn(message: impl Into<String>) {
    let m = message.into();
    tracing::warn!("{m}");
    SINK.with(|s| {
        if let Some(v) = s.borrow_mut().as_mut() {
            v.push(m);
        }
    });
}

/// Collecting warnings on this thread until the guard drops (a nested
/// call joins the outer collection).
#[must_use = "warnings are collected until the guard drops"]
pub struct Collecting {
    owner: bool,
}

/// Start collecting this thread's warnings.
pub fn collect() -> Collecting {
    SINK.with(|s| {
        let mut s = s.borrow_mut();
        let owner = s.is_none();
        if owner {
            *s = Some(Vec::new());
        }
        Collecting { owner }
    })
}

impl Drop for Collecting {
    fn drop(&mut self) {
        if self.owner {
            SINK.with(|s| *s.borrow_mut() = None);
        }
    }
}

/// The warnings collected so far on this thread.
pub fn so_far() -> Vec<String> {
    SINK.with(|s| s.borrow().clone().unwrap_or_default())
}

#[cfg(test)]
mod tests {
    #[test]
    fn warnings_are_collected_per_scope() {
        super::warn("before");
        assert!(super::so_far().is_empty());
        {
            let _g = super::collect();
            super::warn("one");
            {
                let _inner = super::collect();
                super::warn("two");
            }
            assert_eq!(super::so_far(), vec!["one", "two"]);
        }
        assert!(super::so_far().is_empty());
    }
}
