//! A counting global allocator for tests that bound what a reader may allocate: the
//! hostile-header tests of every reader (a file claiming 10^9 elements must fail in under a
//! second and under 100 MB) install it with `#[global_allocator]` and call [`measure`].
//!
//! The counters are process-wide, so a test binary using it should run its measurements from
//! one `#[test]` (concurrent tests would add to each other's peak).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, counting live bytes and their peak.
pub struct PeakAlloc;

// SAFETY: every call is forwarded unchanged to `System`; only the counters are added.
unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = System.alloc(layout);
        if !p.is_null() {
            add(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = System.alloc_zeroed(layout);
        if !p.is_null() {
            add(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout);
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = System.realloc(ptr, layout, new_size);
        if !p.is_null() {
            CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
            add(new_size);
        }
        p
    }
}

fn add(n: usize) {
    let now = CURRENT.fetch_add(n, Ordering::Relaxed) + n;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

/// What one call cost.
#[derive(Debug, Clone, Copy)]
pub struct Cost {
    /// Wall time.
    pub time: Duration,
    /// Most bytes live at once during the call, above what was live when it started.
    pub peak_bytes: usize,
}

/// Runs `f` and reports its wall time and peak allocation (meaningful only where
/// [`PeakAlloc`] is the global allocator; zero bytes otherwise).
pub fn measure<T>(f: impl FnOnce() -> T) -> (T, Cost) {
    let base = CURRENT.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let t = Instant::now();
    let out = f();
    let time = t.elapsed();
    let peak_bytes = PEAK.load(Ordering::Relaxed).saturating_sub(base);
    (out, Cost { time, peak_bytes })
}

/// What every hostile-input test promises of a reader: `f` fails, its message contains each of
/// `expect`, and it gives up in under a second and under 100 MB (the bytes are measured only
/// where [`PeakAlloc`] is the global allocator). Panics naming `what` otherwise; returns the
/// message.
pub fn assert_refused_fast<T, E: std::fmt::Display>(
    what: &str,
    f: impl FnOnce() -> Result<T, E>,
    expect: &[&str],
) -> String {
    let (res, cost) = measure(f);
    let Err(e) = res else {
        panic!("{what}: accepted");
    };
    let msg = e.to_string();
    for x in expect {
        assert!(msg.contains(x), "{what}: message does not say '{x}': {msg}");
    }
    assert!(
        cost.time.as_secs_f64() < 1.0,
        "{what}: took {:?}",
        cost.time
    );
    assert!(
        cost.peak_bytes < 100 << 20,
        "{what}: peak {} bytes",
        cost.peak_bytes
    );
    msg
}
