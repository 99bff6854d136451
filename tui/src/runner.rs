//! The terminal side: one loop `select! { biased; input, station messages, tick }` followed by
//! one draw, generic over the ratatui backend; and the crossterm setup that restores the
//! terminal on exit and on panic. Nothing is ever printed to the screen but the frame: logs go
//! through `tracing` to wherever the embedding program sends them (a file).

use std::io;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::frames::FrameWriter;
use crossterm::event::{self, Event as CtEvent, KeyEvent};
use ratatui::Terminal;
use ratatui::backend::{Backend, CrosstermBackend};
use tokio::sync::mpsc;

use crate::app::{App, StationMsg};
use crate::gamepad::{self, Pad, PadMsg};
use crate::request::Request;
use crate::view::map_key;
use crate::{conn, ui};

/// Redraw period when something changed (the frame rate's floor while snapshots arrive).
pub const FRAME: Duration = Duration::from_millis(40);
/// What the station sends is drawn at most this often (10 frames/s: enough for the eye and
/// for the charts' 60 s window); a key or pad input draws at once.
pub const STATION_REDRAW: Duration = Duration::from_millis(100);

/// Errors of the console.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// The terminal could not be set up or written.
    #[error("terminal: {0}")]
    Terminal(#[from] io::Error),
}

/// An input event from the operator.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// A key press.
    Key(KeyEvent),
    /// The terminal changed size.
    Resize,
    /// A gamepad message: a poll's state or a notice.
    Pad(PadMsg),
}

/// How the console runs.
#[derive(Debug, Clone)]
pub struct ConsoleOptions {
    /// The station's socket.
    pub socket: PathBuf,
    /// The name other clients see as the lease holder (e.g. `console@laptop`).
    pub client_name: String,
    /// Read a gamepad (`--gamepad`).
    pub gamepad: bool,
    /// The gamepad's layouts and tuning (the console config's `[gamepad]` table).
    pub pad: gamepad::Settings,
}

impl ConsoleOptions {
    /// Options for a console on the station at `socket`, holding leases as `client_name`, no
    /// gamepad. The console needs nothing else to show a replay: it recognises one from the
    /// station's snapshots (`SwarmSnapshot.replay`, and links that cannot transmit), shows the
    /// timeline bar, and greys out everything that would transmit.
    pub fn new(socket: impl Into<PathBuf>, client_name: impl Into<String>) -> Self {
        ConsoleOptions {
            socket: socket.into(),
            client_name: client_name.into(),
            gamepad: false,
            pad: gamepad::Settings::default(),
        }
    }
}

/// What a loop run did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopStats {
    /// Frames drawn.
    pub frames: u64,
    /// Station messages handled.
    pub messages: u64,
}

fn term_err<E: std::fmt::Display>(e: E) -> io::Error {
    io::Error::other(e.to_string())
}

/// The console loop on any backend: input first, then station messages, then the tick; an
/// input is drawn at once, station messages at most every [`STATION_REDRAW`]. Returns when the app quits, the channels close, or `until`.
pub async fn run_loop<B: Backend>(
    terminal: &mut Terminal<B>,
    app: &mut App,
    inputs: &mut mpsc::Receiver<Input>,
    station: &mut mpsc::Receiver<StationMsg>,
    mut send: impl FnMut(Request),
    until: Option<Instant>,
) -> io::Result<LoopStats> {
    let t0 = Instant::now();
    let now = || t0.elapsed().as_millis() as u64;
    let mut tick = tokio::time::interval(FRAME);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut pad = Pad::new(app.gamepad.config);
    let mut last_pad: Option<Instant> = None;
    let mut stats = LoopStats::default();
    let mut dirty = true;
    let mut inputs_open = true;
    terminal.draw(|f| ui::draw(f, app)).map_err(term_err)?;
    stats.frames += 1;
    let mut last_draw = Instant::now();
    loop {
        let mut draw_now = false;
        tokio::select! {
            biased;
            ev = inputs.recv(), if inputs_open => {
                match ev {
                    Some(Input::Key(k)) => {
                        if let Some(a) = map_key(k, app.view.modal.as_ref(), app.view.pane) {
                            for r in app.on_action(a, now()) { send(r) }
                        }
                    }
                    Some(Input::Resize) => {}
                    Some(Input::Pad(m)) => {
                        let dt = last_pad.map(|t| t.elapsed().as_secs_f32()).unwrap_or(0.0).min(0.2);
                        last_pad = matches!(m, PadMsg::State(_)).then(Instant::now);
                        for r in app.on_pad(&mut pad, m, dt, now()) { send(r) }
                    }
                    None => inputs_open = false,
                }
                draw_now = true;
            }
            msg = station.recv() => {
                let Some(msg) = msg else { break };
                for r in app.on_station(msg, now()) { send(r) }
                stats.messages += 1;
                // Coalesce a burst: draw once for all that is waiting.
                let mut n = 0;
                while n < 256 {
                    let Ok(m) = station.try_recv() else { break };
                    for r in app.on_station(m, now()) { send(r) }
                    stats.messages += 1;
                    n += 1;
                }
                dirty = true;
            }
            _ = tick.tick() => {
                for r in app.on_tick(now()) { send(r) }
                if app.view.status.is_some() { dirty = true; }
                draw_now = dirty && last_draw.elapsed() >= STATION_REDRAW;
            }
        }
        if app.quit {
            break;
        }
        if draw_now {
            terminal.draw(|f| ui::draw(f, app)).map_err(term_err)?;
            stats.frames += 1;
            dirty = false;
            last_draw = Instant::now();
        }
        if until.is_some_and(|u| Instant::now() >= u) {
            break;
        }
    }
    Ok(stats)
}

/// Put the terminal back: cooked mode, main screen, visible cursor.
pub fn restore_terminal() {
    let _ = crossterm::terminal::disable_raw_mode();
    let _ = crossterm::execute!(
        io::stdout(),
        crossterm::terminal::LeaveAlternateScreen,
        crossterm::cursor::Show
    );
}

/// Raw mode and alternate screen, with a panic hook that restores the terminal first.
pub fn setup_terminal() -> io::Result<Terminal<CrosstermBackend<FrameWriter<io::Stdout>>>> {
    setup_terminal_on(FrameWriter::new(io::stdout()))
}

/// A writer that counts the bytes written through it.
pub struct Counting<W> {
    inner: W,
    bytes: Arc<AtomicU64>,
}

impl<W: io::Write> io::Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// [`setup_terminal`] drawing through `out` (stdout, or a [`Counting`] stdout, in whole frames).
fn setup_terminal_on<W: io::Write>(out: W) -> io::Result<Terminal<CrosstermBackend<W>>> {
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        restore_terminal();
        prev(info);
    }));
    crossterm::terminal::enable_raw_mode()?;
    crossterm::execute!(io::stdout(), crossterm::terminal::EnterAlternateScreen)?;
    let mut t = Terminal::new(CrosstermBackend::new(out))?;
    t.hide_cursor()?;
    t.clear()?;
    Ok(t)
}

/// Read terminal events in a thread (crossterm's reader blocks) until `stop`.
pub fn spawn_input_thread(tx: mpsc::Sender<Input>, stop: Arc<AtomicBool>) {
    let _ = std::thread::Builder::new()
        .name("console-input".into())
        .spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                match event::poll(Duration::from_millis(100)) {
                    Ok(true) => {}
                    Ok(false) => continue,
                    Err(_) => return,
                }
                let ev = match event::read() {
                    Ok(CtEvent::Key(k)) => Input::Key(k),
                    Ok(CtEvent::Resize(..)) => Input::Resize,
                    Ok(_) => continue,
                    Err(_) => return,
                };
                if tx.blocking_send(ev).is_err() {
                    return;
                }
            }
        });
}

struct Restore(Arc<AtomicBool>);
impl Drop for Restore {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
        restore_terminal();
    }
}

/// Run the console on this terminal against the station at `opts.socket` until the operator
/// quits. Must be called inside a tokio runtime.
pub async fn run(opts: ConsoleOptions) -> Result<(), ConsoleError> {
    let (st_tx, mut st_rx) = mpsc::channel(1024);
    let conn = conn::spawn(opts.socket.clone(), opts.client_name.clone(), st_tx);
    let (in_tx, mut in_rx) = mpsc::channel(256);
    let stop = Arc::new(AtomicBool::new(false));
    let mut terminal = setup_terminal()?;
    let _restore = Restore(stop.clone());
    spawn_input_thread(in_tx.clone(), stop.clone());
    let mut app = App::new();
    app.load_prefs(&crate::prefs::Store::default_path());
    if opts.gamepad {
        app.gamepad.config = opts.pad.config;
        let tx = in_tx.clone();
        gamepad::spawn(
            opts.pad.clone(),
            Box::new(move |m| tx.blocking_send(Input::Pad(m)).is_ok()),
        );
    }
    let c2 = conn.clone();
    run_loop(
        &mut terminal,
        &mut app,
        &mut in_rx,
        &mut st_rx,
        move |r| c2.send(r),
        None,
    )
    .await?;
    // Let a last request (the release on quit) reach the station.
    tokio::time::sleep(Duration::from_millis(300)).await;
    Ok(())
}

/// Result of [`bench`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchReport {
    /// Blimps in the fake swarm.
    pub blimps: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// Frames drawn.
    pub frames: u64,
    /// Frames per second.
    pub fps: f64,
    /// CPU time of the whole process (all threads), s.
    pub cpu_seconds: f64,
    /// CPU use as a percentage of one core.
    pub cpu_percent: f64,
    /// Bytes written to the terminal per second.
    pub bytes_per_s: f64,
}

/// CPU time (user + system) of this process so far, s, from `/proc/self/stat`.
pub fn process_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Fields after the command: state is index 0, utime 11, stime 12 (in clock ticks, 100 Hz).
    let ut: f64 = f.get(11)?.parse().ok()?;
    let st: f64 = f.get(12)?.parse().ok()?;
    Some((ut + st) / 100.0)
}

/// Measure the console on this terminal: a fake swarm of `blimps` publishing snapshots at
/// 25 Hz (each one serialised and parsed as JSON, as the real client does), drawn for
/// `seconds` on the real crossterm backend. Restores the terminal before returning.
pub async fn bench(blimps: usize, seconds: f64, grid: bool) -> Result<BenchReport, ConsoleError> {
    let (st_tx, mut st_rx) = mpsc::channel(64);
    let (_in_tx, mut in_rx) = mpsc::channel(16);
    let feeder = tokio::spawn(async move {
        let mut iv = tokio::time::interval(FRAME);
        let t0 = Instant::now();
        let _ = st_tx
            .send(StationMsg::Conn(conn::ConnState::Connected))
            .await;
        loop {
            iv.tick().await;
            let s = crate::fake::fake_snapshot(blimps, t0.elapsed().as_millis() as u64);
            let line = serde_json::to_string(&s).unwrap_or_default();
            let Ok(parsed) = serde_json::from_str(&line) else {
                continue;
            };
            if st_tx
                .send(StationMsg::Snapshot(Box::new(parsed)))
                .await
                .is_err()
            {
                return;
            }
        }
    });
    let written = Arc::new(AtomicU64::new(0));
    let mut terminal = setup_terminal_on(FrameWriter::new(Counting {
        inner: io::stdout(),
        bytes: written.clone(),
    }))?;
    let stop = Arc::new(AtomicBool::new(false));
    let restore = Restore(stop);
    let mut app = App::new();
    // A tall terminal shows the grid: every blimp on screen.
    if grid {
        app.view.layout = crate::view::Layout::Grid;
    }
    let bytes0 = written.load(Ordering::Relaxed);
    let cpu0 = process_cpu_seconds().unwrap_or(0.0);
    let t0 = Instant::now();
    let until = t0 + Duration::from_secs_f64(seconds);
    let stats = run_loop(
        &mut terminal,
        &mut app,
        &mut in_rx,
        &mut st_rx,
        |_| {},
        Some(until),
    )
    .await?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu = process_cpu_seconds().unwrap_or(0.0) - cpu0;
    feeder.abort();
    drop(restore);
    Ok(BenchReport {
        blimps,
        seconds: wall,
        frames: stats.frames,
        fps: stats.frames as f64 / wall,
        cpu_seconds: cpu,
        cpu_percent: 100.0 * cpu / wall,
        bytes_per_s: (written.load(Ordering::Relaxed) - bytes0) as f64 / wall,
    })
}
