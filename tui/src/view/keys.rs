//! Keys map to [`Action`]s; the mapping depends only on what the view shows (a modal, the
//! parameters pane), so it is a plain function, tested without a terminal.

use crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

use super::{Modal, Pane};

/// Everything the operator can ask for, whatever the input device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// `q`: quit (asks first while holding a blimp in Manual).
    Quit,
    /// `?`: the help overlay.
    Help,
    /// `Esc`: close the modal, clear a typed number.
    Cancel,
    /// `y` / `Enter` in a confirm popup.
    Confirm,
    /// `Tab`: swarm/focus pane ↔ parameters pane.
    SwitchPane,
    /// `↓` / `j`.
    SelectNext,
    /// `↑` / `k`.
    SelectPrev,
    /// A digit: builds a blimp number.
    Digit(u8),
    /// `Enter` after digits: select that blimp (1-based row number).
    SelectTyped,
    /// `m`: take the selected blimp into Manual.
    TakeManual,
    /// `a`: hand the selected blimp back to autonomy.
    Autonomy,
    /// `s`: stop the selected blimp.
    Stop,
    /// `L`: land all.
    LandAll,
    /// `E`: e-stop all.
    EstopAll,
    /// `R`: release the e-stop (asks first).
    EstopRelease,
    /// `+`/`-`: nudge the height setpoint by steps.
    Height(i8),
    /// `←`/`→` or `,`/`.`: nudge the yaw setpoint by steps.
    Yaw(i8),
    /// `f`/`b`: nudge forward thrust by steps.
    Thrust(i8),
    /// `Space`: zero thrust.
    ZeroThrust,
    /// `t`: mark / unmark the selected blimp for a profile push.
    Mark,
    /// Parameters pane: next parameter.
    ParamNext,
    /// Parameters pane: previous parameter.
    ParamPrev,
    /// Parameters pane `Enter`: edit the parameter under the cursor.
    ParamEdit,
    /// Parameters pane `Backspace`: unstage the parameter under the cursor.
    ParamUnstage,
    /// Parameters pane `c`: commit the staged values (asks first).
    ParamCommit,
    /// Parameters pane `r`: read the values again.
    ParamRefresh,
    /// `P`: push a profile file to the marked blimps (or the selected one).
    Push,
    /// `p`: pause / resume a replay.
    ReplayPause,
    /// `[` / `]`: replay slower / faster.
    ReplaySpeed(i8),
    /// `{` / `}`: seek 10 s back / forward.
    ReplaySeek(i8),
    /// `o`: the next order of the swarm (roster, name, attention, battery, loss, age).
    Sort,
    /// `!`: only the blimps that need attention, or all again.
    AttentionOnly,
    /// `F`: only the blimps in the next mode (all, auto, manual, stop, land).
    ModeFilter,
    /// `/`: type a name filter (the swarm follows each key).
    NameFilter,
    /// `g`: the grid of every blimp ↔ the table.
    Layout,
    /// `v`: the field picker (which telemetry fields the focus chart plots).
    Fields,
    /// Field picker `↑`/`↓`: move the cursor.
    FieldMove(i8),
    /// Field picker `Space`/`Enter`: plot the field under the cursor, or stop plotting it.
    FieldToggle,
    /// A character typed into a text field.
    Input(char),
    /// Backspace in a text field.
    InputBackspace,
}

/// The action of a key press, given what is on screen. `None`: the key means nothing here.
pub fn map_key(key: KeyEvent, modal: Option<&Modal>, pane: Pane) -> Option<Action> {
    if key.kind == KeyEventKind::Release {
        return None;
    }
    if key.modifiers.contains(KeyModifiers::CONTROL) {
        return match key.code {
            KeyCode::Char('c') => Some(Action::Quit),
            _ => None,
        };
    }
    if let Some(Modal::Fields { .. }) = modal {
        return match key.code {
            KeyCode::Down | KeyCode::Char('j') => Some(Action::FieldMove(1)),
            KeyCode::Up | KeyCode::Char('k') => Some(Action::FieldMove(-1)),
            KeyCode::Char(' ') | KeyCode::Enter => Some(Action::FieldToggle),
            KeyCode::Char('E') => Some(Action::EstopAll),
            _ => Some(Action::Cancel),
        };
    }
    if let Some(m) = modal {
        return if m.takes_text() {
            match key.code {
                KeyCode::Esc => Some(Action::Cancel),
                KeyCode::Enter => Some(Action::Confirm),
                KeyCode::Backspace => Some(Action::InputBackspace),
                KeyCode::Char(c) => Some(Action::Input(c)),
                _ => None,
            }
        } else if m.is_confirm() {
            match key.code {
                KeyCode::Char('y') | KeyCode::Char('Y') | KeyCode::Enter => Some(Action::Confirm),
                KeyCode::Char('n') | KeyCode::Char('N') | KeyCode::Esc | KeyCode::Char('q') => {
                    Some(Action::Cancel)
                }
                _ => None,
            }
        } else {
            // Information overlays (help, e-stop grid, push results): e-stop stays on its key,
            // everything else closes the overlay.
            match key.code {
                KeyCode::Char('E') => Some(Action::EstopAll),
                KeyCode::Char('R') => Some(Action::EstopRelease),
                _ => Some(Action::Cancel),
            }
        };
    }
    let params = pane == Pane::Params;
    Some(match key.code {
        KeyCode::Char('q') => Action::Quit,
        KeyCode::Char('?') => Action::Help,
        KeyCode::Esc => Action::Cancel,
        KeyCode::Tab | KeyCode::BackTab => Action::SwitchPane,
        KeyCode::Down | KeyCode::Char('j') if params => Action::ParamNext,
        KeyCode::Up | KeyCode::Char('k') if params => Action::ParamPrev,
        KeyCode::Down | KeyCode::Char('j') => Action::SelectNext,
        KeyCode::Up | KeyCode::Char('k') => Action::SelectPrev,
        KeyCode::Char(c @ '0'..='9') => Action::Digit(c as u8 - b'0'),
        KeyCode::Enter if params => Action::ParamEdit,
        KeyCode::Enter => Action::SelectTyped,
        KeyCode::Backspace if params => Action::ParamUnstage,
        KeyCode::Char('c') if params => Action::ParamCommit,
        KeyCode::Char('r') if params => Action::ParamRefresh,
        KeyCode::Char('m') => Action::TakeManual,
        KeyCode::Char('a') => Action::Autonomy,
        KeyCode::Char('s') => Action::Stop,
        KeyCode::Char('L') => Action::LandAll,
        KeyCode::Char('E') => Action::EstopAll,
        KeyCode::Char('R') => Action::EstopRelease,
        KeyCode::Char('+') | KeyCode::Char('=') => Action::Height(1),
        KeyCode::Char('-') | KeyCode::Char('_') => Action::Height(-1),
        KeyCode::Left | KeyCode::Char(',') => Action::Yaw(1),
        KeyCode::Right | KeyCode::Char('.') => Action::Yaw(-1),
        KeyCode::Char('f') => Action::Thrust(1),
        KeyCode::Char('b') => Action::Thrust(-1),
        KeyCode::Char(' ') => Action::ZeroThrust,
        KeyCode::Char('t') => Action::Mark,
        KeyCode::Char('P') => Action::Push,
        KeyCode::Char('p') => Action::ReplayPause,
        KeyCode::Char('[') => Action::ReplaySpeed(-1),
        KeyCode::Char(']') => Action::ReplaySpeed(1),
        KeyCode::Char('{') => Action::ReplaySeek(-1),
        KeyCode::Char('}') => Action::ReplaySeek(1),
        KeyCode::Char('o') => Action::Sort,
        KeyCode::Char('!') => Action::AttentionOnly,
        KeyCode::Char('F') => Action::ModeFilter,
        KeyCode::Char('/') => Action::NameFilter,
        KeyCode::Char('g') => Action::Layout,
        KeyCode::Char('v') => Action::Fields,
        _ => return None,
    })
}

/// The help overlay's lines: key, what it does.
pub const HELP: &[(&str, &str)] = &[
    ("↑↓ j k", "select a blimp (parameters pane: a parameter)"),
    (
        "1-9… Enter",
        "select blimp by number (one-blimp keys wait for Enter)",
    ),
    ("Tab", "swarm view ↔ parameters pane"),
    ("m", "take the selected blimp into Manual"),
    ("+ / -", "height setpoint ± step"),
    ("← → , .", "yaw setpoint ± step"),
    ("f / b", "forward thrust ± step"),
    ("Space", "zero thrust"),
    ("a", "hand back to autonomy"),
    ("s", "stop the selected blimp"),
    ("L", "land all"),
    ("E", "E-STOP ALL (confirmation grid)"),
    ("R", "release the e-stop (asks)"),
    ("t", "mark blimp for a profile push"),
    ("P", "push a profile file to marked blimps"),
    ("Enter c r ⌫", "params: edit, commit, re-read, unstage"),
    ("p [ ] { }", "replay: pause, speed, seek ±10 s"),
    ("o ! F", "sort; show attention only; by mode"),
    ("/ g", "filter by name; grid of every blimp"),
    ("v", "pick the telemetry fields the chart plots"),
    ("q", "quit (asks while holding Manual)"),
];
