//! What the header and the swarm table's title say about the station: the recording of this
//! run (`SwarmSnapshot.recording`, with a red warning when the recorder failed, while flying
//! goes on) and each channel's airtime (`SwarmSnapshot.airtime`).

#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use mochi_tui::fake;
use ratatui::style::Color;

#[test]
fn recording_file_and_size_in_the_header() {
    let a = app(8);
    let s = render(&a, 80, 24);
    let head = s.lines().next().unwrap();
    assert!(head.contains("● rec"), "{head}");
    assert!(
        head.contains("120000"),
        "the file name's time stamp: {head}"
    );
    assert!(head.contains("2.0 MB"), "48 kB/s for 42.3 s: {head}");
    insta::assert_snapshot!("recording_header_80x24", head);
    // With room, the whole file name.
    let wide = render(&a, 160, 48);
    let head = wide.lines().next().unwrap();
    assert!(
        head.contains("● rec mochi-20260101-120000 2.0 MB"),
        "{head}"
    );
    assert!(head.contains("● connected"), "{head}");
}

#[test]
fn a_stopped_or_absent_recorder_is_said_plainly() {
    let mut a = app(8);
    snapshot(&mut a, 8, |s| s.recording = None);
    let head = render(&a, 80, 24).lines().next().unwrap().to_string();
    assert!(head.contains("rec off"), "{head}");
    assert!(
        head.contains("● connected"),
        "room for the words again: {head}"
    );
    snapshot(&mut a, 8, |s| {
        let r = s.recording.as_mut().unwrap();
        r.state = "stopped".into();
    });
    let head = render(&a, 100, 30).lines().next().unwrap().to_string();
    assert!(head.contains("rec stopped"), "{head}");
}

#[test]
fn a_failed_recording_warns_in_red_and_flying_goes_on() {
    let mut a = app(8);
    snapshot(&mut a, 8, |s| {
        let r = s.recording.as_mut().unwrap();
        r.state = "error".into();
        r.error = Some("No space left on device (os error 28)".into());
        r.dropped = 120;
    });
    let s = render(&a, 80, 24);
    assert!(s.lines().next().unwrap().contains("FAILED"), "{s}");
    let buf = render_buffer(&a, 80, 24);
    let (y, bg) = row_with(&buf, "RECORDING STOPPED").expect("the warning line");
    assert_eq!(y, 1, "right under the header");
    assert_eq!(bg, Color::Red);
    let line = s.lines().nth(1).unwrap();
    assert!(
        line.contains("No space left on device") && line.contains("flying goes on"),
        "{line}"
    );
    // The swarm is still there and still flown: Manual is offered as usual.
    assert!(s.contains("blimp-07"));
    take_manual(&mut a);
    a.view.status = None;
    insta::assert_snapshot!(render(&a, 80, 24));
}

#[test]
fn airtime_per_channel_in_the_swarm_title() {
    let a = app(8);
    let s = render(&a, 80, 24);
    let title = s.lines().find(|l| l.contains(" swarm ")).unwrap();
    assert!(title.contains("airtime ch1 53% 10 Hz"), "{title}");
    assert!(!title.contains("throttled"));

    // Two channels, one saturated and throttled.
    let mut a = app(8);
    snapshot(&mut a, 8, |s| {
        s.airtime = vec![fake::fake_airtime(1, 4), fake::fake_airtime(6, 16)];
        s.airtime[1].link = Some(1);
    });
    let s = render(&a, 80, 24);
    let title = s.lines().find(|l| l.contains(" swarm ")).unwrap();
    assert!(title.contains("ch1 27% 10 Hz"), "{title}");
    assert!(title.contains("ch6 95% 7 Hz ⚠throttled"), "{title}");
    let wide = render(&a, 160, 48);
    let title = wide.lines().find(|l| l.contains(" swarm ")).unwrap();
    assert!(
        title.contains("ch6 95% 570/600 fps, 16 blimps at 7 Hz ⚠throttled"),
        "{title}"
    );
    insta::assert_snapshot!("airtime_two_channels_80x24", s);
}
