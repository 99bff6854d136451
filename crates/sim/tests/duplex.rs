//! The in-process way in: tokio duplex streams opened by mochi-link like any byte stream.

use mochi_link::{DongleLink, Incoming};
use mochi_proto::auth::{Key, open};
use mochi_proto::radio::Body;
use mochi_proto::serial::DongleToHost;
use mochi_sim::stream::{Pace, TwinHandle};
use mochi_sim::{Twin, TwinConfig};
use std::collections::BTreeSet;
use std::time::Duration;

#[tokio::test]
async fn two_dongles_on_two_channels_each_see_their_blimps() {
    let key = [5u8; 32];
    let twin = Twin::new(TwinConfig {
        blimps: 6,
        dongles: 2,
        key: Some(key),
        ..TwinConfig::default()
    });
    let mut h = TwinHandle::spawn(twin, Pace::Fast);
    let streams = h.dongle_streams();
    assert_eq!(streams.len(), 2);
    let mut seen = vec![];
    for s in streams {
        let mut link = DongleLink::from_stream(s);
        let hello = link.hello(Duration::from_secs(5)).await.unwrap();
        let mut ids = BTreeSet::new();
        let _ = tokio::time::timeout(Duration::from_secs(5), async {
            while ids.len() < 3 {
                if let Ok(Incoming::Frame(DongleToHost::Received { payload, .. })) =
                    link.recv().await
                    && let Ok((hd, Body::Heartbeat(_))) = open(&Key::new(key), &payload)
                {
                    ids.insert(hd.src);
                }
            }
        })
        .await;
        seen.push((hello.channel, ids));
    }
    // Blimp i is on dongle i mod 2: ids 1,3,5 on channel 1 and 2,4,6 on channel 6.
    assert_eq!(seen[0], (1, [1, 3, 5].into_iter().collect()));
    assert_eq!(seen[1], (6, [2, 4, 6].into_iter().collect()));
    assert!(h.twin().now_us() > 0);
    assert_eq!(h.twin().blimp_truth().len(), 6);
    h.stop().await;
}
