//! The gamepad end to end without a pad: the evdev backend's logic on synthesised event
//! streams of named pads (their documented absinfo and codes, `gamepad::fake`), fed into the
//! console as `run_loop` does, down to the requests the station would get and the line on
//! screen.

#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use mochi_tui::gamepad::backend::{Backend, RESCAN_MS};
use mochi_tui::gamepad::device::DeviceInfo;
use mochi_tui::gamepad::fake::{self, FakeKernel, abs, press, release};
use mochi_tui::gamepad::layout::codes::*;
use mochi_tui::gamepad::{self, Pad, PadMsg, PadNotice, Settings};
use mochi_tui::{App, Request};
use ratatui::style::Color;

/// A console, a mapper and a backend on a scripted kernel, stepped in 10 ms polls.
struct Rig {
    app: App,
    pad: Pad,
    backend: Backend<FakeKernel>,
    t: u64,
    last_state: Option<u64>,
    notices: Vec<PadNotice>,
}

impl Rig {
    fn new(app: App, kernel: FakeKernel) -> Rig {
        Rig::with_settings(app, kernel, Settings::default())
    }

    fn with_settings(app: App, kernel: FakeKernel, settings: Settings) -> Rig {
        Rig {
            pad: Pad::new(settings.config),
            backend: Backend::new(kernel, settings),
            t: app.now_ms,
            app,
            last_state: None,
            notices: Vec::new(),
        }
    }

    fn kernel(&mut self) -> &mut FakeKernel {
        self.backend.kernel_mut()
    }

    /// Run `ms` of polls; the requests the console sent.
    fn run(&mut self, ms: u64) -> Vec<Request> {
        let mut out = Vec::new();
        for _ in 0..ms / 10 {
            self.t += 10;
            for m in self.backend.poll(self.t) {
                let mut dt = 0.0;
                match &m {
                    PadMsg::State(_) => {
                        dt = self
                            .last_state
                            .map(|l| (self.t - l) as f32 / 1000.0)
                            .unwrap_or(0.0);
                        self.last_state = Some(self.t);
                    }
                    PadMsg::Notice(n) => {
                        self.last_state = None;
                        self.notices.push(n.clone());
                    }
                }
                out.extend(self.app.on_pad(&mut self.pad, m, dt, self.t));
            }
            out.extend(self.app.on_tick(self.t));
        }
        out
    }

    /// The latest state the backend sent.
    fn state(&mut self) -> gamepad::PadState {
        for _ in 0..3 {
            self.t += 10;
            if let Some(PadMsg::State(s)) = self.backend.poll(self.t).into_iter().last() {
                return s;
            }
        }
        panic!("no state from the backend");
    }
}

/// This console holding blimp 2 in Manual (granted and confirmed).
fn held() -> App {
    let mut a = app(8);
    take_manual(&mut a);
    grant_manual(&mut a, 30);
    a
}

fn inputs(reqs: &[Request]) -> Vec<mochi_api::methods::ManualInputParams> {
    reqs.iter()
        .filter_map(|r| match r {
            Request::ManualInput(p) => Some(p.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn the_pad_is_found_among_input_devices_by_its_capabilities() {
    let mut r = Rig::new(app(8), FakeKernel::with([fake::touchpad()]));
    r.run(20);
    assert_eq!(
        r.notices,
        vec![PadNotice::NoPad],
        "a touchpad has buttons and axes but is no pad"
    );
    let cases = [
        (fake::xbox_wired(), "xbox-wired"),
        (fake::xbox_bluetooth(), "xbox-bluetooth"),
        (fake::generic_pad(), "generic"),
    ];
    for (pad, layout) in cases {
        let name = pad.name.clone();
        let mut r = Rig::new(app(8), FakeKernel::with([fake::touchpad(), pad]));
        r.run(20);
        assert_eq!(
            r.notices,
            vec![PadNotice::Connected {
                name,
                layout: layout.into()
            }]
        );
        assert_eq!(r.app.gamepad.notice, r.notices.last().cloned());
    }
}

#[test]
fn wired_and_bluetooth_xbox_pads_read_alike_from_their_own_axes() {
    // Left stick full up, right stick half right, right trigger full, on each pad's codes.
    let wired = [abs(ABS_Y, -32768), abs(ABS_RX, 16384), abs(ABS_RZ, 1023)];
    let bt = [abs(ABS_Y, 0), abs(ABS_Z, 32768 + 16384), abs(ABS_GAS, 1023)];
    let half = (0.5 - 0.15) / 0.85;
    for (pad, events) in [
        (fake::xbox_wired(), &wired[..]),
        (fake::xbox_bluetooth(), &bt[..]),
    ] {
        let name = pad.name.clone();
        let mut r = Rig::new(app(8), FakeKernel::with([pad]));
        r.run(20);
        r.kernel().send(events);
        let s = r.state();
        assert!((s.left_y - 1.0).abs() < 1e-3, "{name}: {s:?}");
        assert!((s.right_x - half).abs() < 1e-3, "{name}: {s:?}");
        assert!((s.rt - 1.0).abs() < 1e-3 && s.lt == 0.0, "{name}: {s:?}");
    }
    // On the Bluetooth pad ABS_RZ is the right stick's Y, not a trigger.
    let mut r = Rig::new(app(8), FakeKernel::with([fake::xbox_bluetooth()]));
    r.run(20);
    r.kernel().send(&[abs(ABS_RZ, 65535), abs(ABS_BRAKE, 1023)]);
    let s = r.state();
    assert_eq!((s.rt, s.left_y, s.right_x), (0.0, 0.0, 0.0), "{s:?}");
    assert!((s.lt - 1.0).abs() < 1e-3, "LT is ABS_BRAKE: {s:?}");
}

#[test]
fn sticks_move_the_setpoints_only_beyond_the_deadzone() {
    let mut r = Rig::new(held(), FakeKernel::with([fake::xbox_wired()]));
    let h0 = r.app.manual.as_ref().unwrap().height;
    let y0 = r.app.manual.as_ref().unwrap().yaw;
    r.run(20);
    // 10 % deflections on both sticks, for a second: inside the 0.15 deadzone.
    r.kernel().send(&[abs(ABS_Y, -3277), abs(ABS_RX, 3277)]);
    let quiet = r.run(1000);
    let m = r.app.manual.as_ref().unwrap();
    assert_eq!((m.height, m.yaw), (h0, y0), "{quiet:?}");
    // Full up for a second: 0.5 m/s.
    r.kernel().send(&[abs(ABS_Y, -32768)]);
    let sent = inputs(&r.run(1000));
    assert!(
        sent.len() >= 40,
        "a gamepad drives at 50 Hz: {}",
        sent.len()
    );
    let last = sent.last().unwrap();
    assert!(
        (last.height - (h0 + 0.5)).abs() < 0.03,
        "{} vs {h0}",
        last.height
    );
    assert!(
        (last.yaw - y0).abs() < 1e-6,
        "the right stick stayed in its deadzone"
    );
    // Centred again: the setpoint stays where the stick left it.
    r.kernel().send(&[abs(ABS_Y, 0)]);
    r.run(100);
    let h1 = r.app.manual.as_ref().unwrap().height;
    assert!(inputs(&r.run(500)).iter().all(|p| p.height == h1));
}

#[test]
fn buttons_act_once_per_press() {
    let mut r = Rig::new(app(8), FakeKernel::with([fake::xbox_wired()]));
    r.run(20);
    r.kernel().send(&[press(BTN_EAST)]);
    let reqs = r.run(300);
    assert_eq!(
        reqs,
        vec![Request::TakeManual {
            blimp: mochi_tui::fake::fake_mac(1)
        }],
        "B takes Manual once, however long it is held"
    );
    grant_manual(&mut r.app, 30);
    r.kernel().send(&[release(BTN_EAST)]);
    r.run(50);
    r.kernel().send(&[press(BTN_EAST)]);
    let reqs = r.run(300);
    assert!(
        reqs.contains(&Request::Stop {
            blimp: mochi_tui::fake::fake_mac(1)
        }),
        "B while holding stops: {reqs:?}"
    );
    // The d-pad (a hat axis) selects the next blimp, once per push.
    let before = r.app.view.selected;
    r.kernel().send(&[abs(ABS_HAT0Y, 1)]);
    r.run(300);
    assert_eq!(r.app.view.selected, before + 1);
}

#[test]
fn the_view_button_stops_every_blimp_on_both_xbox_pads() {
    for pad in [fake::xbox_wired(), fake::xbox_bluetooth()] {
        let mut r = Rig::new(held(), FakeKernel::with([pad]));
        r.run(20);
        r.kernel().send(&[press(BTN_SELECT)]);
        let reqs = r.run(200);
        assert_eq!(
            reqs.iter().filter(|q| **q == Request::EstopAll).count(),
            1,
            "{reqs:?}"
        );
    }
}

#[test]
fn an_unplug_mid_drive_zeroes_thrust_and_holds_height_and_a_replug_drives_again() {
    let mut r = Rig::new(held(), FakeKernel::with([fake::xbox_wired()]));
    r.run(20);
    r.kernel()
        .send(&[abs(ABS_RZ, 1023), abs(ABS_Y, -32768), press(BTN_TR)]);
    let drive = inputs(&r.run(500));
    let last = drive.last().unwrap();
    assert_eq!((last.forward, last.aux), (1.0, 1.0), "full RT and RB");
    let path = fake::xbox_wired().path;
    r.kernel().unplug(&path);
    let after = inputs(&r.run(20));
    let m = r.app.manual.clone().unwrap();
    assert_eq!(after.len(), 1, "{after:?}");
    assert_eq!((after[0].forward, after[0].aux), (0.0, 0.0), "thrust off");
    assert!(
        (after[0].height - m.height).abs() < 1e-6 && after[0].height >= last.height,
        "height held where the stick left it"
    );
    assert!(matches!(
        r.app.gamepad.notice,
        Some(PadNotice::Unplugged { .. })
    ));
    // The console keeps the lease alive with the zeroed input while the pad is away, and
    // the screen keeps saying the pad is gone.
    let idle = inputs(&r.run(3 * RESCAN_MS));
    assert!(
        !idle.is_empty()
            && idle
                .iter()
                .all(|p| p.forward == 0.0 && p.height == m.height)
    );
    assert!(matches!(
        r.app.gamepad.notice,
        Some(PadNotice::Unplugged { .. })
    ));
    assert!(render(&r.app, 80, 24).contains("GAMEPAD UNPLUGGED"));
    // Replugged with the View button held: found again, and the held button does nothing
    // until it is pressed again.
    let mut back = fake::xbox_wired();
    back.keys_down = vec![BTN_SELECT];
    r.kernel().plug(back);
    let reqs = r.run(RESCAN_MS + 20);
    assert!(matches!(
        r.app.gamepad.notice,
        Some(PadNotice::Connected { .. })
    ));
    assert!(!reqs.contains(&Request::EstopAll), "{reqs:?}");
    assert_eq!(r.kernel().opens, 2);
    r.kernel().send(&[abs(ABS_RZ, 512)]);
    let again = inputs(&r.run(200));
    assert!(again.last().unwrap().forward > 0.4, "{again:?}");
}

#[test]
fn no_permission_on_dev_input_says_to_join_the_input_group() {
    let mut k = FakeKernel::with([fake::touchpad(), fake::xbox_wired()]);
    k.deny(&fake::touchpad().path);
    k.deny(&fake::xbox_wired().path);
    let mut r = Rig::new(app(8), k);
    r.run(20);
    assert_eq!(
        r.notices,
        vec![PadNotice::NoPermission {
            denied: 2,
            example: "/dev/input/event20".into()
        }]
    );
    let screen = render(&r.app, 80, 24);
    assert!(screen.contains("`input` group"), "{screen}");
}

#[test]
fn a_pad_no_layout_reads_is_named_and_a_users_layout_reads_it() {
    // A flight stick: a trigger button, X/Y and a throttle, no second stick.
    let stick = DeviceInfo {
        path: "/dev/input/event9".into(),
        name: "Thrustmaster T.16000M".into(),
        vendor: 0x044f,
        product: 0xb10a,
        keys: vec![0x120, 0x121],
        axes: vec![
            (ABS_X, range(0, 16383)),
            (ABS_Y, range(0, 16383)),
            (0x06, range(0, 255)),
            (0x07, range(0, 255)),
        ],
        keys_down: Vec::new(),
    };
    let mut r = Rig::new(app(8), FakeKernel::with([stick.clone()]));
    r.run(20);
    assert_eq!(
        r.notices,
        vec![PadNotice::NoLayout {
            name: "Thrustmaster T.16000M".into()
        }]
    );
    let toml = r#"
[[gamepad.layout]]
name = "t16000m"
vendor = 0x044f
left_y = "-ABS_Y"
right_x = "ABS_RUDDER"
rt = "ABS_THROTTLE"
buttons = { BTN_TRIGGER = "manual", BTN_THUMB = "estop" }
"#;
    let settings = Settings::parse(toml, "console.toml").unwrap();
    let mut r = Rig::with_settings(held(), FakeKernel::with([stick]), settings);
    r.run(20);
    assert!(matches!(
        r.notices.last(),
        Some(PadNotice::Connected { layout, .. }) if layout == "t16000m"
    ));
    r.kernel().send(&[press(0x121)]);
    assert!(r.run(100).contains(&Request::EstopAll));
}

fn range(min: i32, max: i32) -> mochi_tui::gamepad::device::AbsRange {
    mochi_tui::gamepad::device::AbsRange {
        min,
        max,
        flat: 0,
        value: (min + max) / 2,
    }
}

/// The gamepad's notice drawn on the 80×24 swarm screen.
fn screen_with(n: PadNotice) -> String {
    let mut a = app(8);
    a.on_pad(&mut Pad::default(), PadMsg::Notice(n), 0.0, T);
    render(&a, 80, 24)
}

#[test]
fn gamepad_problems_are_on_screen_in_words() {
    let cases = [
        ("gamepad_none_found", PadNotice::NoPad),
        (
            "gamepad_no_permission",
            PadNotice::NoPermission {
                denied: 14,
                example: "/dev/input/event0".into(),
            },
        ),
        (
            "gamepad_unplugged",
            PadNotice::Unplugged {
                name: "Xbox Wireless Controller".into(),
            },
        ),
        (
            "gamepad_no_backend",
            PadNotice::NoBackend {
                why: "this build reads pads on Linux only (build with the `gamepad` feature for gilrs)"
                    .into(),
            },
        ),
    ];
    for (name, n) in cases {
        let s = screen_with(n.clone());
        assert!(s.lines().nth(1).unwrap().contains("GAMEPAD"), "{s}");
        assert!(s.contains("blimp-07"), "the swarm is still shown: {s}");
        insta::assert_snapshot!(name, s);
    }
    // A problem is red; the note that the console is still looking is yellow.
    let mut a = app(8);
    a.gamepad.notice = Some(PadNotice::NoPermission {
        denied: 1,
        example: "/dev/input/event3".into(),
    });
    let (y, bg) = row_with(&render_buffer(&a, 80, 24), "GAMEPAD").unwrap();
    assert_eq!((y, bg), (1, Color::Red));
    a.gamepad.notice = Some(PadNotice::NoPad);
    assert_eq!(
        row_with(&render_buffer(&a, 80, 24), "GAMEPAD").unwrap().1,
        Color::Yellow
    );
    // A pad that works takes no room.
    a.gamepad.notice = Some(PadNotice::Connected {
        name: "Xbox Wireless Controller".into(),
        layout: "xbox-bluetooth".into(),
    });
    assert!(!render(&a, 80, 24).contains("GAMEPAD"));
}
