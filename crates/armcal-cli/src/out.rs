//! Standard output that a closed pipe cannot break: `armcal calibrate … | head -1` ends its printing
//! quietly when the reader goes away, and the command finishes its work with its usual exit status.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

static CLOSED: AtomicBool = AtomicBool::new(false);

/// Writes `args` to standard output; after the first failed write (a closed pipe) nothing more is written.
pub fn write(args: std::fmt::Arguments) {
    if CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    if out.write_fmt(args).and_then(|()| out.flush()).is_err() {
        CLOSED.store(true, Ordering::Relaxed);
    }
}

/// `println!` that stops quietly on a closed standard output.
macro_rules! say {
    () => {
        $crate::out::write(format_args!("\n"))
    };
    ($($t:tt)*) => {
        $crate::out::write(format_args!("{}\n", format_args!($($t)*)))
    };
}

/// `print!` that stops quietly on a closed standard output.
macro_rules! say_raw {
    ($($t:tt)*) => {
        $crate::out::write(format_args!($($t)*))
    };
}
