//! The kernel side on Linux, through the pure-Rust `evdev` crate (ioctls and reads on
//! `/dev/input/event*`; no libudev): a scan opens every event node to read its capabilities,
//! the chosen pad stays open in non-blocking mode, and a read that fails (`ENODEV` once it is
//! unplugged) ends it.

use std::io;
use std::path::{Path, PathBuf};

use evdev::{Device, EventType};

use super::device::{AbsRange, DeviceInfo, Kernel, OpenError, RawEvent, ReadError, Scanned};

/// The event devices under a folder (`/dev/input`).
pub struct Evdev {
    dir: PathBuf,
    dev: Option<Device>,
}

impl Evdev {
    /// Read the event devices under `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Evdev {
        Evdev {
            dir: dir.into(),
            dev: None,
        }
    }

    fn nodes(&self) -> Vec<PathBuf> {
        let Ok(rd) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut v: Vec<PathBuf> = rd
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("event"))
            })
            .collect();
        v.sort();
        v
    }
}

fn info(path: &Path, d: &Device) -> DeviceInfo {
    let id = d.input_id();
    DeviceInfo {
        path: path.to_path_buf(),
        name: d.name().unwrap_or("unnamed input device").to_string(),
        vendor: id.vendor(),
        product: id.product(),
        keys: d
            .supported_keys()
            .map(|k| k.iter().map(|c| c.code()).collect())
            .unwrap_or_default(),
        axes: d
            .get_absinfo()
            .map(|it| {
                it.map(|(c, a)| {
                    (
                        c.0,
                        AbsRange {
                            min: a.minimum(),
                            max: a.maximum(),
                            flat: a.flat(),
                            value: a.value(),
                        },
                    )
                })
                .collect()
            })
            .unwrap_or_default(),
        keys_down: d
            .get_key_state()
            .map(|k| k.iter().map(|c| c.code()).collect())
            .unwrap_or_default(),
    }
}

impl Kernel for Evdev {
    fn scan(&mut self) -> Vec<Scanned> {
        self.nodes()
            .into_iter()
            .filter_map(|p| match Device::open(&p) {
                Ok(d) => Some(Scanned::Device(info(&p, &d))),
                Err(e) if e.kind() == io::ErrorKind::PermissionDenied => Some(Scanned::Denied(p)),
                Err(_) => None,
            })
            .collect()
    }

    fn open(&mut self, path: &Path) -> Result<DeviceInfo, OpenError> {
        self.dev = None;
        let d = Device::open(path).map_err(|e| match e.kind() {
            io::ErrorKind::PermissionDenied => OpenError::Denied(path.to_path_buf()),
            _ => OpenError::Other(path.to_path_buf(), e.to_string()),
        })?;
        d.set_nonblocking(true)
            .map_err(|e| OpenError::Other(path.to_path_buf(), e.to_string()))?;
        let i = info(path, &d);
        self.dev = Some(d);
        Ok(i)
    }

    fn read(&mut self, out: &mut Vec<RawEvent>) -> Result<(), ReadError> {
        let Some(d) = self.dev.as_mut() else {
            return Err(ReadError::Gone("not open".into()));
        };
        let gone = match d.fetch_events() {
            Ok(events) => {
                for e in events {
                    match e.event_type() {
                        EventType::KEY => out.push(RawEvent::Key {
                            code: e.code(),
                            down: e.value() != 0,
                        }),
                        EventType::ABSOLUTE => out.push(RawEvent::Abs {
                            code: e.code(),
                            value: e.value(),
                        }),
                        _ => {}
                    }
                }
                None
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => None,
            Err(e) => Some(e.to_string()),
        };
        match gone {
            None => Ok(()),
            Some(why) => {
                self.dev = None;
                Err(ReadError::Gone(why))
            }
        }
    }

    fn close(&mut self) {
        self.dev = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gamepad::backend::Backend;
    use crate::gamepad::{PadMsg, PadNotice, Settings};

    #[test]
    fn a_folder_without_pads_is_no_pad_and_nodes_that_are_no_devices_are_skipped() {
        let dir = tempfile::tempdir().expect("temp dir");
        std::fs::write(dir.path().join("event0"), b"not a device").expect("write");
        std::fs::write(dir.path().join("mouse0"), b"").expect("write");
        let mut k = Evdev::new(dir.path());
        assert!(k.scan().is_empty());
        assert!(matches!(
            k.open(&dir.path().join("event0")),
            Err(OpenError::Other(..))
        ));
        assert!(k.read(&mut Vec::new()).is_err(), "nothing open");
        let mut b = Backend::new(Evdev::new(dir.path().join("missing")), Settings::default());
        assert_eq!(b.poll(0), vec![PadMsg::Notice(PadNotice::NoPad)]);
    }
}
