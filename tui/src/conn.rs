//! The Connection to the station: connect, name this client, subscribe, forward every
//! notification and answer to the app, and reconnect with a capped exponential backoff when
//! the socket goes away. The backoff and the state shown in the header are plain data.

use std::path::PathBuf;
use std::time::Duration;

use mochi_api::Client;
use tokio::sync::{mpsc, watch};

use crate::request::{CallError, Request};
pub use crate::state::ConnState;
use crate::state::StationMsg;

/// Snapshot rate the console subscribes at, Hz.
pub const SNAPSHOT_HZ: f32 = 25.0;

/// Reconnection backoff: `first`, doubled each failure, never above `cap`; the delays are
/// `mochi_proto::peer::Backoff`'s, the one backoff of the project.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    timing: mochi_proto::peer::Backoff,
    attempts: u32,
}

impl Backoff {
    /// A backoff from `first` up to `cap`.
    pub fn new(first: Duration, cap: Duration) -> Self {
        let ms = |d: Duration| u64::try_from(d.as_millis()).unwrap_or(u64::MAX);
        Backoff {
            timing: mochi_proto::peer::Backoff {
                base_ms: ms(first),
                max_ms: ms(cap),
                max_attempts: u8::MAX,
            },
            attempts: 0,
        }
    }
    /// The delay before the next attempt (and count a failure).
    pub fn fail(&mut self) -> Duration {
        self.attempts += 1;
        let sent = u8::try_from(self.attempts).unwrap_or(u8::MAX);
        Duration::from_millis(self.timing.delay(sent))
    }
    /// Failures since the last success.
    pub fn attempts(&self) -> u32 {
        self.attempts
    }
    /// A success: start again from `first`.
    pub fn reset(&mut self) {
        self.attempts = 0;
    }
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff::new(Duration::from_millis(200), Duration::from_secs(5))
    }
}

/// The app's side of the connection: where requests go.
#[derive(Clone)]
pub struct ConnHandle {
    requests: mpsc::Sender<Request>,
    manual: watch::Sender<Option<mochi_api::methods::ManualInputParams>>,
}

impl ConnHandle {
    /// Send a request; its answer comes back as [`StationMsg::Reply`]. Manual inputs travel in
    /// their own latest-wins lane so that a slow command never delays driving.
    pub fn send(&self, req: Request) {
        match req {
            Request::ManualInput(p) => {
                self.manual.send_replace(Some(p));
            }
            other => {
                if self.requests.try_send(other).is_err() {
                    tracing::warn!("console request queue full; request dropped");
                }
            }
        }
    }
}

/// Start the connection task. Must be called inside a tokio runtime.
pub fn spawn(socket: PathBuf, client_name: String, to_app: mpsc::Sender<StationMsg>) -> ConnHandle {
    let (req_tx, req_rx) = mpsc::channel(256);
    let (man_tx, man_rx) = watch::channel(None);
    tokio::spawn(run(socket, client_name, to_app, req_rx, man_rx));
    ConnHandle {
        requests: req_tx,
        manual: man_tx,
    }
}

async fn run(
    socket: PathBuf,
    name: String,
    to_app: mpsc::Sender<StationMsg>,
    mut req_rx: mpsc::Receiver<Request>,
    mut man_rx: watch::Receiver<Option<mochi_api::methods::ManualInputParams>>,
) {
    let mut backoff = Backoff::default();
    loop {
        let attempt = backoff.attempts() + 1;
        if to_app
            .send(StationMsg::Conn(ConnState::Connecting { attempt }))
            .await
            .is_err()
        {
            return;
        }
        let error = match connect(&socket, &name, &to_app).await {
            Ok((client, mut notes)) => {
                backoff.reset();
                if to_app
                    .send(StationMsg::Conn(ConnState::Connected))
                    .await
                    .is_err()
                {
                    return;
                }
                loop {
                    tokio::select! {
                        biased;
                        r = man_rx.changed() => {
                            if r.is_err() { return; }
                            let input = man_rx.borrow_and_update().clone();
                            if let Some(p) = input {
                                let c = client.clone();
                                let tx = to_app.clone();
                                // Awaited in order: the lane is latest-wins, so it never queues up.
                                let res = c.manual_input(&p).await.map(|_| serde_json::Value::Bool(true));
                                if let Err(e) = res {
                                    let _ = tx.send(StationMsg::Reply { req: Request::ManualInput(p), result: Err(e.into()) }).await;
                                }
                            }
                        }
                        req = req_rx.recv() => {
                            let Some(req) = req else { return };
                            let c = client.clone();
                            let tx = to_app.clone();
                            tokio::spawn(async move {
                                let result = req.call(&c).await;
                                let _ = tx.send(StationMsg::Reply { req, result }).await;
                            });
                        }
                        n = notes.recv() => {
                            let Some(n) = n else { break };
                            if let Some(m) = StationMsg::from_notification(&n)
                                && to_app.send(m).await.is_err() { return; }
                        }
                    }
                }
                "the station closed the connection".to_string()
            }
            Err(e) => e,
        };
        let delay = backoff.fail();
        let state = ConnState::Reconnecting {
            attempt: backoff.attempts(),
            retry_ms: delay.as_millis() as u64,
            error,
        };
        if to_app.send(StationMsg::Conn(state)).await.is_err() {
            return;
        }
        // While away, refuse requests at once rather than queueing them silently.
        let sleep = tokio::time::sleep(delay);
        tokio::pin!(sleep);
        loop {
            tokio::select! {
                _ = &mut sleep => break,
                req = req_rx.recv() => {
                    let Some(req) = req else { return };
                    let _ = to_app.send(StationMsg::Reply { req, result: Err(CallError::local("not connected to the station")) }).await;
                }
            }
        }
    }
}

async fn connect(
    socket: &std::path::Path,
    name: &str,
    to_app: &mpsc::Sender<StationMsg>,
) -> Result<(Client, mochi_api::Notifications), String> {
    let (client, notes) = Client::connect(socket).await.map_err(|e| e.to_string())?;
    client.hello(name).await.map_err(|e| e.to_string())?;
    match client.info().await {
        Ok(info) => {
            let _ = to_app.send(StationMsg::Info(info)).await;
        }
        Err(e) => tracing::warn!("station.info failed: {e}"),
    }
    match client.snapshot().await {
        Ok(s) => {
            let _ = to_app.send(StationMsg::Snapshot(Box::new(s))).await;
        }
        Err(e) => tracing::warn!("swarm.snapshot failed: {e}"),
    }
    client
        .subscribe(SNAPSHOT_HZ, true)
        .await
        .map_err(|e| e.to_string())?;
    Ok((client, notes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_up_to_the_cap_and_resets_on_success() {
        let mut b = Backoff::new(Duration::from_millis(200), Duration::from_secs(1));
        let d: Vec<u64> = (0..5).map(|_| b.fail().as_millis() as u64).collect();
        assert_eq!(d, vec![200, 400, 800, 1000, 1000]);
        assert_eq!(b.attempts(), 5);
        b.reset();
        assert_eq!(b.attempts(), 0);
        assert_eq!(b.fail(), Duration::from_millis(200));
    }
}
