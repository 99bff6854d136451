//! Pseudo-terminal way in: one pty pair per simulated dongle; a host opens the slave path
//! with its real serial code, exactly as it would open `/dev/ttyACM0`.
//!
//! The twin's own side is put in raw mode right after `openpty`, before any byte is written
//! (bytes written earlier would be echoed and line-buffered). The twin keeps the slave open
//! as well, so a host may come and go without the master seeing EIO. An optional stable
//! symlink per dongle always points at the current slave. [`PtyServer::unplug`] simulates
//! pulling the USB plug: the pair is closed (the host sees its port vanish), the dongle
//! reboots, and a new pair appears behind the same symlink.

use crate::twin::Twin;
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use std::collections::VecDeque;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// Bytes kept for a host that does not read, per dongle; older bytes are dropped.
const OUT_CAP: usize = 256 * 1024;

/// Why the pty server failed.
#[derive(Debug, thiserror::Error)]
pub enum PtyError {
    /// A system call failed.
    #[error("{what}: {source}")]
    Sys {
        /// What was being done.
        what: &'static str,
        /// The error.
        #[source]
        source: nix::Error,
    },
    /// A symlink could not be made.
    #[error("symlink {path}: {source}", path = .path.display())]
    Link {
        /// The link path.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
}

fn sys(what: &'static str) -> impl FnOnce(nix::Error) -> PtyError {
    move |source| PtyError::Sys { what, source }
}

struct Port {
    master: OwnedFd,
    _slave: OwnedFd,
    path: PathBuf,
    link: Option<PathBuf>,
    out: VecDeque<u8>,
}

fn open_port(link: Option<&Path>) -> Result<Port, PtyError> {
    let pair = nix::pty::openpty(None, None).map_err(sys("openpty"))?;
    // Raw mode before anything is written.
    let mut t = tcgetattr(&pair.slave).map_err(sys("tcgetattr"))?;
    cfmakeraw(&mut t);
    tcsetattr(&pair.slave, SetArg::TCSANOW, &t).map_err(sys("tcsetattr"))?;
    let flags = fcntl(&pair.master, FcntlArg::F_GETFL).map_err(sys("fcntl"))?;
    let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
    fcntl(&pair.master, FcntlArg::F_SETFL(flags)).map_err(sys("fcntl"))?;
    let path = nix::unistd::ttyname(&pair.slave).map_err(sys("ttyname"))?;
    if let Some(l) = link {
        relink(l, &path)?;
    }
    Ok(Port {
        master: pair.master,
        _slave: pair.slave,
        path,
        link: link.map(Path::to_path_buf),
        out: VecDeque::new(),
    })
}

/// Points `link` at `target` atomically (symlink beside it, then rename over it).
fn relink(link: &Path, target: &Path) -> Result<(), PtyError> {
    let err = |source| PtyError::Link {
        path: link.to_path_buf(),
        source,
    };
    let mut tmp = link.as_os_str().to_owned();
    tmp.push(".new");
    let tmp = PathBuf::from(tmp);
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).map_err(err)?;
    std::fs::rename(&tmp, link).map_err(err)
}

/// What the server is told to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PtyControl {
    /// Unplug one dongle (or every dongle with `None`).
    Unplug(Option<usize>),
    /// End the server cleanly.
    Stop,
}

/// One dongle's device, as announced.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PtyDevice {
    /// Dongle index.
    pub dongle: usize,
    /// The slave device path (e.g. `/dev/pts/7`).
    pub path: PathBuf,
    /// The stable symlink, if any.
    pub link: Option<PathBuf>,
}

/// The twin served on pseudo-terminals.
pub struct PtyServer {
    twin: Twin,
    ports: Vec<Port>,
    /// Simulated seconds per real second.
    pub speed: f64,
}

impl PtyServer {
    /// Opens one pty per dongle of `twin`; `links[d]` is dongle d's stable symlink.
    pub fn new(twin: Twin, links: &[PathBuf]) -> Result<Self, PtyError> {
        let mut ports = Vec::new();
        for d in 0..twin.dongle_count() {
            ports.push(open_port(links.get(d).map(PathBuf::as_path))?);
        }
        Ok(Self {
            twin,
            ports,
            speed: 1.0,
        })
    }

    /// The devices, one per dongle.
    pub fn devices(&self) -> Vec<PtyDevice> {
        self.ports
            .iter()
            .enumerate()
            .map(|(d, p)| PtyDevice {
                dongle: d,
                path: p.path.clone(),
                link: p.link.clone(),
            })
            .collect()
    }

    /// The twin (ground truth, faults).
    pub fn twin(&mut self) -> &mut Twin {
        &mut self.twin
    }

    /// Unplugs dongle `d`: closes its pty, reboots the dongle, opens a new pty (same link).
    pub fn unplug(&mut self, d: usize) -> Result<(), PtyError> {
        if d >= self.ports.len() {
            return Ok(());
        }
        let link = self.ports[d].link.clone();
        // Drop the old pair first: the host's port goes away.
        drop(self.ports.remove(d));
        self.twin.unplug(d);
        let new = open_port(link.as_deref())?;
        self.ports.insert(d, new);
        Ok(())
    }

    /// Moves bytes between the ptys and the twin's dongles (never blocks).
    pub fn pump(&mut self) {
        let mut buf = [0u8; 4096];
        for (d, p) in self.ports.iter_mut().enumerate() {
            loop {
                match nix::unistd::read(&p.master, &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => self.twin.write_serial(d, &buf[..n]),
                }
            }
            p.out.extend(self.twin.take_serial(d));
            if p.out.len() > OUT_CAP {
                let excess = p.out.len() - OUT_CAP;
                p.out.drain(..excess);
            }
            while !p.out.is_empty() {
                let (a, _) = p.out.as_slices();
                match nix::unistd::write(&p.master, a) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => {
                        p.out.drain(..n);
                    }
                }
            }
        }
    }

    /// Serves until told to stop: advances the twin at `speed` × real time, pumps bytes,
    /// obeys `ctl`; `notify` hears the devices after every unplug.
    pub async fn serve(
        mut self,
        mut ctl: mpsc::Receiver<PtyControl>,
        mut notify: impl FnMut(&[PtyDevice]),
    ) -> Result<Twin, PtyError> {
        let start = Instant::now();
        let sim0 = self.twin.now_us();
        let mut tick = tokio::time::interval(Duration::from_millis(5));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                c = ctl.recv() => match c {
                    Some(PtyControl::Unplug(which)) => {
                        let all: Vec<usize> = match which {
                            Some(d) => vec![d],
                            None => (0..self.ports.len()).collect(),
                        };
                        for d in all {
                            self.unplug(d)?;
                        }
                        notify(&self.devices());
                    }
                    Some(PtyControl::Stop) | None => break,
                },
                _ = tick.tick() => {
                    self.pump();
                    let target = sim0 + (start.elapsed().as_secs_f64() * self.speed * 1e6) as u64;
                    self.twin.step_until(target);
                    self.pump();
                }
            }
        }
        for p in &self.ports {
            if let Some(l) = &p.link {
                let _ = std::fs::remove_file(l);
            }
        }
        Ok(self.twin)
    }
}
