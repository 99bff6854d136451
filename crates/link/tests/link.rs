//! mochi-link over an in-memory duplex and over a real pseudo-terminal pair.

#![allow(clippy::unwrap_used)]

use std::os::fd::AsRawFd;
use std::time::Duration;

use mochi_link::{DongleLink, FramedLink, Incoming, LinkError};
use mochi_proto::ids::Mac;
use mochi_proto::serial::{DongleToHost, Hello, HostToDongle};

/// The device side of a link: sends what a dongle sends, receives what a host sends.
type DeviceLink = FramedLink<DongleToHost, HostToDongle>;

fn hello() -> Hello {
    Hello {
        proto_major: mochi_proto::version::PROTO_MAJOR,
        proto_minor: mochi_proto::version::PROTO_MINOR,
        fw_version: (0, 1, 0),
        mac: Mac([0x24, 0x6f, 0x28, 0x00, 0x00, 0x01]),
        channel: 1,
        peer_slots: 19,
    }
}

/// A `Received` frame carrying every byte value (0x00 included) in its payload.
fn all_bytes_frame(i: u8) -> DongleToHost {
    let mut payload = heapless::Vec::new();
    for b in 0..250u16 {
        payload.push((b as u8).wrapping_add(i)).unwrap();
    }
    DongleToHost::Received {
        src: Mac([2, 0, 0, 0, 0, i]),
        rssi: -40 - i as i8,
        payload,
    }
}

/// A tiny fake dongle: answers HelloRequest and Ping, then sends `n` radio frames.
async fn fake_dongle(mut dev: DeviceLink, n: u8) -> DeviceLink {
    loop {
        match dev.recv().await.unwrap() {
            Incoming::Frame(HostToDongle::HelloRequest) => {
                dev.send(&DongleToHost::Hello(hello())).await.unwrap();
            }
            Incoming::Frame(HostToDongle::Ping { nonce }) => {
                dev.send(&DongleToHost::Pong { nonce }).await.unwrap();
                for i in 0..n {
                    dev.send(&all_bytes_frame(i)).await.unwrap();
                }
                return dev;
            }
            other => panic!("unexpected {other:?}"),
        }
    }
}

async fn exercise_host(host: &mut DongleLink, n: u8) {
    let h = host.hello(Duration::from_secs(5)).await.unwrap();
    assert_eq!(h, hello());
    host.send(&HostToDongle::Ping { nonce: 0xdead_beef })
        .await
        .unwrap();
    assert_eq!(
        host.recv().await.unwrap(),
        Incoming::Frame(DongleToHost::Pong { nonce: 0xdead_beef })
    );
    for i in 0..n {
        assert_eq!(
            host.recv().await.unwrap(),
            Incoming::Frame(all_bytes_frame(i))
        );
    }
}

#[tokio::test]
async fn duplex_roundtrips_frames_both_ways() {
    let (a, b) = tokio::io::duplex(1024);
    let mut host = DongleLink::from_stream(a);
    let dev = tokio::spawn(fake_dongle(DeviceLink::from_stream(b), 50));
    exercise_host(&mut host, 50).await;
    drop(dev.await.unwrap());
    // The device went away: the host sees Closed, not a hang or garbage.
    assert!(matches!(host.recv().await, Err(LinkError::Closed)));
}

#[tokio::test]
async fn damaged_frames_are_reported_and_the_stream_goes_on() {
    use tokio::io::AsyncWriteExt;
    let (a, mut b) = tokio::io::duplex(4096);
    let mut host = DongleLink::from_stream(a);
    let mut buf = [0u8; mochi_proto::frame::MAX_FRAME];
    let n = mochi_proto::frame::encode(&DongleToHost::Pong { nonce: 7 }, &mut buf).unwrap();
    let mut damaged = buf[..n].to_vec();
    damaged[1] ^= 0x55;
    b.write_all(b"garbage\0").await.unwrap();
    b.write_all(&damaged).await.unwrap();
    b.write_all(&buf[..n]).await.unwrap();
    let mut bad = 0;
    loop {
        match host.recv().await.unwrap() {
            Incoming::Bad(_) => bad += 1,
            Incoming::Frame(f) => {
                assert_eq!(f, DongleToHost::Pong { nonce: 7 });
                break;
            }
        }
    }
    assert_eq!(
        bad, 2,
        "the garbage and the damaged frame are each reported"
    );
    assert_eq!(host.decoder_stats().dropped(), 2);
}

#[tokio::test]
async fn hello_times_out_when_nobody_answers() {
    let (a, _b) = tokio::io::duplex(1024);
    let mut host = DongleLink::from_stream(a);
    let err = host.hello(Duration::from_millis(100)).await.unwrap_err();
    assert!(matches!(err, LinkError::Timeout(_)));
}

#[tokio::test]
async fn opening_a_missing_port_is_a_clear_error() {
    let err = match DongleLink::open_serial("/dev/does-not-exist-mochi", 115_200) {
        Err(e) => e,
        Ok(_) => panic!("opened a missing port"),
    };
    assert!(
        err.to_string().contains("/dev/does-not-exist-mochi"),
        "{err}"
    );
}

/// A real pseudo-terminal: the host opens the slave path with the real serial-port code, as it
/// would open /dev/ttyACM0; the fake dongle sits on the master side.
#[tokio::test]
async fn pty_roundtrips_frames_and_reports_unplug() {
    let pty = nix::pty::openpty(None, None).unwrap();
    let slave_path =
        std::fs::read_link(format!("/proc/self/fd/{}", pty.slave.as_raw_fd())).unwrap();
    let mut host = DongleLink::open_serial(&slave_path, 921_600).unwrap();
    // The host's open put the tty in raw mode; now the device side may talk.
    drop(pty.slave);
    let master = tokio::fs::File::from_std(std::fs::File::from(pty.master));
    let dev = tokio::spawn(fake_dongle(DeviceLink::from_stream(master), 40));
    exercise_host(&mut host, 40).await;
    // Unplug: the device side closes; the host's reads end with Closed.
    drop(dev.await.unwrap());
    let r = tokio::time::timeout(Duration::from_secs(5), host.recv())
        .await
        .unwrap();
    assert!(matches!(r, Err(LinkError::Closed)), "{r:?}");
}
