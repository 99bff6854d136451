//! `mochi blimp status|mode|stop|land|manual|estop|test-actuators|calibrate-esc|service`: commands to the swarm through
//! the station, each confirmed by the blimps.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use mochi_api::methods::{self as m, ManualInputParams};
use mochi_api::{CommandResult, Mode};

use crate::cmd_station::{connect, print_json, runtime};
use crate::out::outln;

/// Drive the swarm: status, modes, stop, land, Manual, e-stop, service.
#[derive(clap::Args, Debug)]
pub struct BlimpArgs {
    /// API socket of the station (default: $MOCHI_SOCKET, else
    /// $XDG_RUNTIME_DIR/mochi/station.sock).
    #[arg(long, global = true, env = "MOCHI_SOCKET", value_name = "PATH")]
    pub socket: Option<PathBuf>,
    /// Print JSON.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub cmd: BlimpCmd,
}

/// A blimp subcommand.
#[derive(clap::Subcommand, Debug)]
pub enum BlimpCmd {
    /// One line per blimp: mode, state, height above launch, yaw (degrees), battery, link,
    /// lease, drift.
    Status,
    /// Ask a blimp for a mode: stop, auto, auto_balloon, auto_goal, land.
    Mode {
        /// Blimp (name, id or MAC).
        blimp: String,
        /// Mode.
        #[arg(value_parser = parse_mode)]
        mode: Mode,
    },
    /// Stop one blimp's actuators.
    Stop {
        /// Blimp.
        blimp: String,
    },
    /// Land one blimp, or `all`.
    Land {
        /// Blimp or `all`.
        blimp: String,
    },
    /// Take a blimp into Manual, hold the given setpoints for a while, hand it back.
    Manual {
        /// Blimp.
        blimp: String,
        /// Height setpoint, m above the blimp's launch point (default: where it is).
        #[arg(long, value_parser = parse_finite)]
        height: Option<f32>,
        /// Yaw setpoint, degrees (default: where it is).
        #[arg(long, allow_hyphen_values = true, value_parser = parse_finite)]
        yaw: Option<f32>,
        /// Forward thrust, -1..1.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = parse_forward)]
        forward: f32,
        /// How long to hold it, s: 0 to 600.
        #[arg(long, default_value_t = 5.0, allow_hyphen_values = true, value_parser = parse_seconds)]
        seconds: f32,
        /// Mode to hand back to.
        #[arg(long, default_value = "auto", value_parser = parse_mode)]
        then: Mode,
    },
    /// E-stop every blimp (broadcast burst, then per-blimp confirmation).
    Estop {
        /// Release the e-stop instead (needs --yes).
        #[arg(long)]
        release: bool,
        /// Confirm the release.
        #[arg(long)]
        yes: bool,
    },
    /// Bench check: each motor and servo in turn at low power, for --ms each (asks first;
    /// the blimp must be disarmed or landed).
    TestActuators {
        /// Blimp.
        blimp: String,
        /// Level, 0-1 (the blimp also caps motors at its `service_max` parameter).
        #[arg(long, default_value_t = 0.15)]
        level: f64,
        /// How long each actuator runs, ms.
        #[arg(long, default_value_t = 800)]
        ms: u64,
        /// Do not ask.
        #[arg(long)]
        yes: bool,
    },
    /// Calibrate the ESCs: full throttle, then minimum (PROPELLERS OFF; asks first; the blimp
    /// must be disarmed or landed).
    CalibrateEsc {
        /// Blimp.
        blimp: String,
        /// Do not ask.
        #[arg(long)]
        yes: bool,
    },
    /// Maintenance: `esc_calibrate` or `actuator_test` (spins motors: needs --yes).
    Service {
        /// Blimp.
        blimp: String,
        /// Service: `esc_calibrate` or `actuator_test`.
        #[arg(value_parser = parse_service)]
        service: m::Service,
        /// `actuator_test`: the actuator, 0-3.
        #[arg(long)]
        index: Option<u8>,
        /// `actuator_test`: the level, 0-1.
        #[arg(long)]
        level: Option<f32>,
        /// `actuator_test`: how long, ms (1-10000).
        #[arg(long)]
        ms: Option<u16>,
        /// Confirm.
        #[arg(long)]
        yes: bool,
    },
}

/// The longest `mochi blimp manual` hold, s.
pub const MAX_HOLD_S: f32 = 600.0;

/// A finite number (NaN and infinities are refused by name).
fn parse_finite(s: &str) -> Result<f32, String> {
    let v: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_nan() {
        return Err("NaN is not a number".into());
    }
    if v.is_infinite() {
        return Err(format!("{v} is not a finite number"));
    }
    Ok(v)
}

/// `--forward`: -1 to 1.
fn parse_forward(s: &str) -> Result<f32, String> {
    let v = parse_finite(s)?;
    if !(-1.0..=1.0).contains(&v) {
        return Err(format!("{v} is outside -1..=1"));
    }
    Ok(v)
}

/// `--seconds`: 0 to [`MAX_HOLD_S`].
fn parse_seconds(s: &str) -> Result<f32, String> {
    let v = parse_finite(s)?;
    if !(0.0..=MAX_HOLD_S).contains(&v) {
        return Err(format!("{v} s is outside 0..={MAX_HOLD_S} s"));
    }
    Ok(v)
}

/// A mode word (`stop`, `auto`, `auto_balloon`, `auto_goal`, `land`).
fn parse_mode(s: &str) -> Result<Mode, String> {
    Mode::parse(s)
        .filter(|m| m.commandable())
        .ok_or_else(|| format!("{s:?}: stop, auto, auto_balloon, auto_goal or land"))
}

fn parse_service(s: &str) -> Result<m::Service, String> {
    serde_json::from_value(serde_json::Value::from(s))
        .map_err(|_| format!("{s:?}: esc_calibrate or actuator_test"))
}

fn print_results(rs: &[CommandResult]) -> bool {
    for r in rs {
        outln!(
            "{:<12} {:<12} attempts {:>2}  {:>5} ms  {}",
            r.blimp,
            if r.confirmed {
                "confirmed"
            } else {
                "UNCONFIRMED"
            },
            r.attempts,
            r.elapsed_ms,
            r.detail.as_deref().unwrap_or("")
        );
    }
    rs.iter().all(|r| r.confirmed)
}

/// Asks on the terminal unless `yes`; refuses without a terminal to ask on.
fn confirm(yes: bool, question: &str) -> anyhow::Result<bool> {
    use std::io::{BufRead, IsTerminal, Write};
    if yes {
        return Ok(true);
    }
    if !std::io::stdin().is_terminal() {
        anyhow::bail!("{question}: this moves actuators; pass --yes to confirm without a terminal");
    }
    print!("{question} [y/N] ");
    std::io::stdout().flush()?;
    let mut line = String::new();
    std::io::stdin().lock().read_line(&mut line)?;
    Ok(matches!(line.trim(), "y" | "Y" | "yes"))
}

/// The actuators `TestActuator` indexes, in the brain's order.
const ACTUATORS: [&str; 4] = ["motor 1", "motor 2", "servo 1", "servo 2"];

fn code(ok: bool) -> ExitCode {
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// `mochi blimp status`'s table: one row per blimp. Heights are above the blimp's launch
/// point (where its barometer was zeroed), yaw in degrees, link loss the station's counts
/// both ways over its window and in total, as in the console.
pub fn status_table(s: &mochi_api::SwarmSnapshot, width: Option<u16>) -> comfy_table::Table {
    let mut t = crate::table::new(
        &[
            "blimp",
            "mode",
            "state",
            "h above launch m",
            "yaw°",
            "batt V",
            "loss (window)",
            "loss (total)",
            "rssi",
            "lease",
            "flags",
        ],
        &[3, 4, 5, 8],
        width,
    );
    for b in &s.blimps {
        let tm = b.telemetry.as_ref();
        let mut flags = Vec::new();
        if !b.known {
            flags.push("unknown");
        }
        if !b.online {
            flags.push("offline");
        }
        if b.params.drift {
            flags.push("drift");
        }
        if b.params.uncommitted {
            flags.push("uncommitted");
        }
        if b.proto_mismatch {
            flags.push("proto-mismatch");
        }
        let dash = || "-".to_string();
        t.add_row(vec![
            b.label().to_string(),
            b.mode.map(Mode::as_str).unwrap_or("-").to_string(),
            b.state
                .map(mochi_api::FlightState::as_str)
                .unwrap_or("-")
                .to_string(),
            tm.map(|t| format!("{:.2}", t.height)).unwrap_or_else(dash),
            tm.map(|t| format!("{:.0}", t.yaw.to_degrees()))
                .unwrap_or_else(dash),
            b.battery_v.map(|v| format!("{v:.2}")).unwrap_or_else(dash),
            mochi_tui::ui::loss_counts(&b.link.rx_window, &b.link.tx_window),
            mochi_tui::ui::loss_counts(&b.link.rx_total, &b.link.tx_total),
            b.link.rssi.map(|r| r.to_string()).unwrap_or_else(dash),
            b.lease
                .as_ref()
                .map(|l| l.holder.clone())
                .unwrap_or_else(dash),
            flags.join(","),
        ]);
    }
    t
}

/// `mochi blimp …`.
pub fn run(args: BlimpArgs) -> anyhow::Result<ExitCode> {
    runtime()?.block_on(async move {
        let (c, _n) = connect(args.socket.as_deref(), "mochi-blimp").await?;
        let json = args.json;
        let results = |rs: Vec<CommandResult>| -> anyhow::Result<ExitCode> {
            if json {
                print_json(&rs)?;
                Ok(code(rs.iter().all(|r| r.confirmed)))
            } else {
                Ok(code(print_results(&rs)))
            }
        };
        match args.cmd {
            BlimpCmd::Status => {
                let s = c.call::<m::Snapshot>(&m::NoParams {}).await?;
                if json {
                    print_json(&s)?;
                    return Ok(ExitCode::SUCCESS);
                }
                for l in &s.links {
                    outln!(
                        "link {} {}{}",
                        l.name,
                        l.state,
                        l.error
                            .as_ref()
                            .map(|e| format!(" ({e})"))
                            .unwrap_or_default()
                    );
                }
                crate::table::print(&status_table(&s, None));
                Ok(ExitCode::SUCCESS)
            }
            BlimpCmd::Mode { blimp, mode } => results(
                c.call::<m::SetMode>(&m::SetModeParams { blimp, mode })
                    .await?,
            ),
            BlimpCmd::Stop { blimp } => results(c.call::<m::Stop>(&m::BlimpParam { blimp }).await?),
            BlimpCmd::Land { blimp } => results(c.call::<m::Land>(&m::BlimpParam { blimp }).await?),
            BlimpCmd::Manual {
                blimp,
                height,
                yaw,
                forward,
                seconds,
                then,
            } => {
                let take = c
                    .call::<m::ManualTake>(&m::OneBlimpParam {
                        blimp: blimp.clone(),
                    })
                    .await?;
                let snap = c.call::<m::Snapshot>(&m::NoParams {}).await?;
                let here = snap.blimps.iter().find(|b| {
                    b.name.as_deref() == Some(&blimp)
                        || b.mac == blimp
                        || b.id.map(|i| i.to_string()) == Some(blimp.clone())
                });
                let t = here.and_then(|b| b.telemetry.clone()).unwrap_or_default();
                let input = ManualInputParams {
                    blimp: blimp.clone(),
                    height: height.unwrap_or(t.height),
                    yaw: yaw.map(f32::to_radians).unwrap_or(t.yaw),
                    forward,
                    aux: 0.0,
                };
                let until = tokio::time::Instant::now() + Duration::from_secs_f32(seconds);
                while tokio::time::Instant::now() < until {
                    c.call::<m::ManualInput>(&input).await?;
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                let rel = c
                    .call::<m::ManualRelease>(&m::ReleaseParams {
                        blimp,
                        mode: Some(then),
                    })
                    .await?;
                results(vec![take, rel])
            }
            BlimpCmd::Estop { release, yes } => {
                if release {
                    if !yes {
                        anyhow::bail!("releasing the e-stop lets blimps fly again: add --yes");
                    }
                    let p = m::ConfirmParams { confirm: true };
                    return results(c.call::<m::EstopRelease>(&p).await?);
                }
                let rep = c.call::<m::EstopAll>(&m::NoParams {}).await?;
                if json {
                    print_json(&rep)?;
                } else {
                    outln!("e-stop: burst of {} broadcasts", rep.burst);
                    outln!("confirmed:   {}", rep.confirmed.join(", "));
                    outln!(
                        "UNREACHABLE: {}",
                        if rep.unreachable.is_empty() {
                            "none".into()
                        } else {
                            rep.unreachable.join(", ")
                        }
                    );
                }
                Ok(code(rep.unreachable.is_empty()))
            }
            BlimpCmd::TestActuators {
                blimp,
                level,
                ms,
                yes,
            } => {
                if !(0.0..=1.0).contains(&level) || ms > 10_000 {
                    anyhow::bail!("--level must be 0-1 and --ms at most 10000");
                }
                let q = format!(
                    "Run each motor and servo of {blimp} in turn at {:.0} % for {ms} ms?",
                    level * 100.0
                );
                if !confirm(yes, &q)? {
                    outln!("nothing sent");
                    return Ok(ExitCode::FAILURE);
                }
                let mut all = Vec::new();
                for (index, what) in ACTUATORS.iter().enumerate() {
                    if !json {
                        outln!("{what} …");
                    }
                    let p = m::ServiceParams {
                        blimp: blimp.clone(),
                        service: m::Service::ActuatorTest,
                        confirm: true,
                        index: u8::try_from(index).ok(),
                        level: Some(level as f32),
                        ms: u16::try_from(ms).ok(),
                    };
                    let rs = c.call::<m::ServiceCall>(&p).await?;
                    let ok = rs.iter().all(|r| r.confirmed);
                    all.extend(rs);
                    if !ok {
                        break;
                    }
                    // Let the test end before the next one: the blimp takes one at a time.
                    tokio::time::sleep(std::time::Duration::from_millis(ms + 300)).await;
                }
                results(all)
            }
            BlimpCmd::CalibrateEsc { blimp, yes } => {
                let q = format!(
                    "Calibrate the ESCs of {blimp} (full throttle, then minimum: propellers off)?"
                );
                if !confirm(yes, &q)? {
                    outln!("nothing sent");
                    return Ok(ExitCode::FAILURE);
                }
                let p = m::ServiceParams {
                    blimp,
                    service: m::Service::EscCalibrate,
                    confirm: true,
                    index: None,
                    level: None,
                    ms: None,
                };
                results(c.call::<m::ServiceCall>(&p).await?)
            }
            BlimpCmd::Service {
                blimp,
                service,
                index,
                level,
                ms,
                yes,
            } => {
                let p = m::ServiceParams {
                    blimp,
                    service,
                    confirm: yes,
                    index,
                    level,
                    ms,
                };
                results(c.call::<m::ServiceCall>(&p).await?)
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_api::{BlimpView, LossCounts, SwarmSnapshot, TelemetryView};

    fn swarm() -> SwarmSnapshot {
        let mut known = BlimpView {
            mac: "02:4d:42:00:00:00".into(),
            name: Some("mochi-01".into()),
            known: true,
            online: true,
            mode: Some(Mode::Auto),
            telemetry: Some(TelemetryView {
                height: 1.5,
                yaw: std::f32::consts::FRAC_PI_2,
                ..Default::default()
            }),
            ..Default::default()
        };
        known.link.rx_window = LossCounts {
            lost: 2,
            expected: 100,
        };
        known.link.tx_window = LossCounts {
            lost: 0,
            expected: 20,
        };
        known.link.rx_total = LossCounts {
            lost: 40,
            expected: 3000,
        };
        // Not in the roster: its label is its MAC, longer than any name.
        let unknown = BlimpView {
            mac: "02:4d:42:00:00:63".into(),
            online: true,
            ..Default::default()
        };
        SwarmSnapshot {
            blimps: vec![known, unknown],
            ..Default::default()
        }
    }

    #[test]
    fn status_rows_line_up_at_every_width_with_heights_yaw_degrees_and_loss_counts() {
        for width in [60u16, 80, 120, 200] {
            let lines = crate::table::lines(&status_table(&swarm(), Some(width)));
            let text = lines.join("\n");
            for l in &lines {
                assert!(l.chars().count() <= usize::from(width), "{width}:\n{text}");
            }
            // Each blimp's row starts its second column where the header's does.
            let mode_at = lines[0].find("mode").expect("mode column");
            // (A cell too long for its column wraps within it, so match the label's start.)
            for label in ["moch", "02:4"] {
                let row = lines
                    .iter()
                    .find(|l| l.starts_with(label))
                    .unwrap_or_else(|| panic!("{label} at width {width}:\n{text}"));
                let gap = row.find(' ').unwrap_or(row.len());
                let second = row[gap..].find(|c: char| c != ' ').map(|i| i + gap);
                assert_eq!(second, Some(mode_at), "{width}:\n{text}");
            }
        }
        let wide = crate::table::lines(&status_table(&swarm(), None)).join("\n");
        assert!(
            wide.contains("h above launch m") && wide.contains("yaw°"),
            "{wide}"
        );
        let row = wide
            .lines()
            .find(|l| l.starts_with("mochi-01"))
            .unwrap_or("");
        assert!(row.contains(" 1.50 ") && row.contains(" 90 "), "{row}");
        assert!(
            row.contains("rx 2/100 tx 0/20") && row.contains("rx 40/3000 tx 0/0"),
            "{row}"
        );
    }
}
