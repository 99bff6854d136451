//! Standard output for subcommands that print a lot (`mochi blimp status`, `param list`,
//! `roster`, `decode`, …): a closed pipe (`mochi param list | head`) ends the process
//! quietly with status 0, as the reader has all it wanted. `println!` would panic instead.
//! Any other write error (a full disk) ends the process with a one-line message and
//! status 1 from [`line`], and is returned by the [`stdout`] writer.

use std::fmt;
use std::io::{self, Write};

/// Exit status when the reader of standard output went away.
pub const BROKEN_PIPE_STATUS: i32 = 0;

/// Print one line to standard output (see the module docs).
pub fn line(args: fmt::Arguments<'_>) {
    let mut o = io::stdout().lock();
    if let Err(e) = quiet(o.write_fmt(args).and_then(|()| o.write_all(b"\n"))) {
        eprintln!("mochi: error: writing standard output: {e}");
        std::process::exit(1);
    }
}

/// Print `v` as pretty JSON on one or more lines.
pub fn json<T: serde::Serialize>(v: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(v)?;
    line(format_args!("{text}"));
    Ok(())
}

/// A writer on standard output (buffered) that exits quietly on a closed pipe.
pub fn stdout() -> io::BufWriter<Quiet<io::StdoutLock<'static>>> {
    io::BufWriter::new(Quiet(io::stdout().lock()))
}

/// A writer that ends the process quietly when its reader went away.
pub struct Quiet<W>(pub W);

impl<W: Write> Write for Quiet<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let r = self.0.write(buf);
        if let Err(e) = &r {
            exit_if_broken_pipe(e);
        }
        r
    }

    fn flush(&mut self) -> io::Result<()> {
        quiet(self.0.flush())
    }
}

fn quiet(r: io::Result<()>) -> io::Result<()> {
    if let Err(e) = &r {
        exit_if_broken_pipe(e);
    }
    r
}

fn exit_if_broken_pipe(e: &io::Error) {
    if e.kind() == io::ErrorKind::BrokenPipe {
        std::process::exit(BROKEN_PIPE_STATUS);
    }
}

/// `println!` that never panics on a closed pipe (see [`line`]).
macro_rules! outln {
    () => {
        $crate::out::line(format_args!(""))
    };
    ($($arg:tt)*) => {
        $crate::out::line(format_args!($($arg)*))
    };
}
pub(crate) use outln;
