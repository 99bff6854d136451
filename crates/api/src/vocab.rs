//! The API's vocabulary: every closed set of words the station and its clients exchange
//! (modes, flight states, e-stop states, link states, event levels, recording states,
//! parameter kinds), as enums that travel as snake_case strings.
//!
//! A word this build does not know (from a newer station) decodes to the explicit
//! `Unknown` variant, which shows as `unknown`: never to a default that looks like a real
//! value. The JSON Schema of each enum lists the known words only.

use std::borrow::Cow;
use std::fmt;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};

macro_rules! vocab {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = $s:literal,)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
        pub enum $name {
            $($(#[$vm])* #[serde(rename = $s)] $v,)*
            /// A word this build does not know (sent by a newer station); shown as `unknown`.
            #[default]
            #[serde(other, rename = "unknown")]
            Unknown,
        }

        impl $name {
            /// Every known word, in documentation order.
            pub const KNOWN: &'static [$name] = &[$($name::$v,)*];

            /// The wire word (`unknown` for [`Self::Unknown`]).
            pub fn as_str(self) -> &'static str {
                match self {
                    $($name::$v => $s,)*
                    $name::Unknown => "unknown",
                }
            }

            /// The known value for `word`, `None` for any other word.
            pub fn parse(word: &str) -> Option<Self> {
                match word {
                    $($s => Some($name::$v),)*
                    _ => None,
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.pad(self.as_str())
            }
        }

        impl From<&str> for $name {
            /// The value of a word; [`Self::Unknown`] for a word this build does not know.
            fn from(word: &str) -> Self {
                Self::parse(word).unwrap_or($name::Unknown)
            }
        }

        impl PartialEq<&str> for $name {
            fn eq(&self, word: &&str) -> bool {
                self.as_str() == *word
            }
        }

        impl JsonSchema for $name {
            fn schema_name() -> Cow<'static, str> {
                stringify!($name).into()
            }
            fn json_schema(_: &mut SchemaGenerator) -> Schema {
                json_schema!({ "type": "string", "enum": [$($s,)*] })
            }
        }
    };
}

vocab! {
    /// A blimp's mode (what it was asked to do).
    Mode {
        /// Motors off, hold nothing.
        Stop = "stop",
        /// Operator control under a lease (`manual.take`).
        Manual = "manual",
        /// Autonomy: balloon search and goal delivery.
        Auto = "auto",
        /// Autonomy, balloons only.
        AutoBalloon = "auto_balloon",
        /// Autonomy, goal only.
        AutoGoal = "auto_goal",
        /// Descend and stop.
        Land = "land",
    }
}

impl Mode {
    /// A mode `blimp.set_mode` and `manual.release` can ask for: every known mode but Manual
    /// (which goes through `manual.take`).
    pub fn commandable(self) -> bool {
        !matches!(self, Mode::Manual | Mode::Unknown)
    }
}

vocab! {
    /// What a blimp is actually doing (its flight state machine).
    FlightState {
        /// Starting up.
        Booting = "booting",
        /// Arming the ESCs.
        Arming = "arming",
        /// ESC calibration (a service command).
        CalibratingEsc = "calibrating_esc",
        /// Motors disarmed.
        Disarmed = "disarmed",
        /// Flown by an operator.
        Manual = "manual",
        /// Manual lease lapsed: holding height, thrust stopped.
        LeaseHold = "lease_hold",
        /// Searching for balloons.
        RandomWalk = "random_walk",
        /// Flying to a goal.
        MoveToGoal = "move_to_goal",
        /// Passing through a goal.
        PassThroughGoal = "pass_through_goal",
        /// Descending.
        Landing = "landing",
        /// On the ground.
        Landed = "landed",
        /// Emergency-stopped (latched).
        Estopped = "estopped",
        /// Battery too low to fly.
        LowBattery = "low_battery",
        /// Running a service command.
        Service = "service",
    }
}

vocab! {
    /// A blimp's e-stop state as the station knows it.
    EstopState {
        /// No e-stop in force.
        None = "none",
        /// Sent, waiting for the blimp's confirmation.
        Pending = "pending",
        /// The blimp confirmed it is stopped.
        Confirmed = "confirmed",
        /// The blimp never confirmed before the deadline.
        Unreachable = "unreachable",
        /// Sent on a link that cannot confirm (the legacy link): unconfirmed.
        Sent = "sent",
    }
}

vocab! {
    /// State of a link (dongle).
    LinkState {
        /// Talking to the dongle.
        Up = "up",
        /// Opening the port or waiting for the dongle's Hello.
        Connecting = "connecting",
        /// Not connected (retrying).
        Down = "down",
        /// The dongle speaks another protocol version.
        Incompatible = "incompatible",
    }
}

vocab! {
    /// Severity of an event.
    EventLevel {
        /// For the record.
        Info = "info",
        /// Needs attention.
        Warn = "warn",
        /// Something failed.
        Error = "error",
    }
}

vocab! {
    /// State of the station's recording.
    RecordingState {
        /// Writing.
        Recording = "recording",
        /// Finished, summary written.
        Stopped = "stopped",
        /// A write failed: the recording stopped, flying goes on.
        Error = "error",
    }
}

vocab! {
    /// Type of a parameter.
    ParamKind {
        /// `true` / `false`.
        Bool = "bool",
        /// 32-bit signed integer.
        I32 = "i32",
        /// 32-bit float.
        F32 = "f32",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_travel_as_snake_case_and_an_unknown_word_stays_unknown() {
        assert_eq!(
            serde_json::to_string(&Mode::AutoBalloon).unwrap(),
            "\"auto_balloon\""
        );
        let m: Mode = serde_json::from_str("\"auto_goal\"").unwrap();
        assert_eq!(m, Mode::AutoGoal);
        // A newer station's word: explicit Unknown, shown as such.
        let m: Mode = serde_json::from_str("\"hover\"").unwrap();
        assert_eq!(m, Mode::Unknown);
        assert_eq!(m.to_string(), "unknown");
        let e: EstopState = serde_json::from_str("\"exploded\"").unwrap();
        assert_eq!(e, EstopState::Unknown);
        assert_ne!(e, EstopState::None);
        for s in FlightState::KNOWN {
            let back: FlightState = serde_json::from_value(serde_json::json!(s.as_str())).unwrap();
            assert_eq!(back, *s);
        }
        assert!(!Mode::Manual.commandable() && !Mode::Unknown.commandable());
        assert!(Mode::Land.commandable());
    }
}

vocab! {
    /// A numeric telemetry field the station keeps a time series of (`swarm.series`'s
    /// `fields`); its unit and how it is read from [`crate::TelemetryView`] are
    /// [`SeriesField::unit`] and [`SeriesField::value`].
    SeriesField {
        /// Height, m.
        Height = "height",
        /// Height setpoint, m.
        HeightSp = "height_sp",
        /// Vertical speed, m/s.
        Vz = "vz",
        /// Yaw, rad.
        Yaw = "yaw",
        /// Yaw setpoint, rad.
        YawSp = "yaw_sp",
        /// Yaw rate, rad/s.
        YawRate = "yaw_rate",
        /// Forward command, -1…1.
        Forward = "forward",
        /// Battery, V.
        BatteryV = "battery_v",
        /// Motor 0 output, 0…1.
        Motor0 = "motor0",
        /// Motor 1 output, 0…1.
        Motor1 = "motor1",
        /// Servo 0 output.
        Servo0 = "servo0",
        /// Servo 1 output.
        Servo1 = "servo1",
    }
}
