//! In-process way in: the twin advanced by a tokio task, each dongle's serial port offered
//! as a [`tokio::io::DuplexStream`] carrying exactly the bytes a USB dongle would (the same
//! framing), so a host uses its real serial code on it (`mochi --sim`, tests).

use crate::twin::Twin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;

/// How fast simulated time runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pace {
    /// `factor` × real time (1.0 = real time).
    RealTime(f64),
    /// As fast as the machine allows (tests).
    Fast,
}

/// A running twin.
pub struct TwinHandle {
    streams: Vec<Option<DuplexStream>>,
    twin: Arc<Mutex<Twin>>,
    stop: watch::Sender<bool>,
    task: JoinHandle<()>,
}

/// Size of each duplex pipe, bytes.
const PIPE: usize = 64 * 1024;

impl TwinHandle {
    /// Starts advancing `twin` at `pace` on the current tokio runtime.
    pub fn spawn(twin: Twin, pace: Pace) -> Self {
        let n = twin.dongle_count();
        let twin = Arc::new(Mutex::new(twin));
        let (stop, stop_rx) = watch::channel(false);
        let mut streams = Vec::new();
        let mut writers = Vec::new();
        for d in 0..n {
            let (host, ours) = tokio::io::duplex(PIPE);
            streams.push(Some(host));
            let (mut rd, mut wr) = tokio::io::split(ours);
            let tw = twin.clone();
            tokio::spawn(async move {
                let mut buf = [0u8; 4096];
                loop {
                    match rd.read(&mut buf).await {
                        Ok(0) | Err(_) => break,
                        Ok(k) => lock(&tw).write_serial(d, &buf[..k]),
                    }
                }
            });
            let (tx, mut rx) = mpsc::channel::<Vec<u8>>(1024);
            tokio::spawn(async move {
                while let Some(b) = rx.recv().await {
                    if wr.write_all(&b).await.is_err() {
                        break;
                    }
                }
            });
            writers.push(tx);
        }
        let tw = twin.clone();
        let task = tokio::spawn(run(tw, pace, writers, stop_rx));
        Self {
            streams,
            twin,
            stop,
            task,
        }
    }

    /// Takes dongle `d`'s host-side stream (once).
    pub fn take_stream(&mut self, d: usize) -> Option<DuplexStream> {
        self.streams.get_mut(d).and_then(Option::take)
    }

    /// Takes every dongle's host-side stream.
    pub fn dongle_streams(&mut self) -> Vec<DuplexStream> {
        self.streams.iter_mut().filter_map(Option::take).collect()
    }

    /// Locks the twin for ground truth, fault injection or events.
    pub fn twin(&self) -> MutexGuard<'_, Twin> {
        lock(&self.twin)
    }

    /// Stops the twin's task and waits for it.
    pub async fn stop(self) {
        let _ = self.stop.send(true);
        let _ = self.task.await;
    }
}

fn lock(t: &Mutex<Twin>) -> MutexGuard<'_, Twin> {
    t.lock().unwrap_or_else(|p| p.into_inner())
}

async fn run(
    twin: Arc<Mutex<Twin>>,
    pace: Pace,
    writers: Vec<mpsc::Sender<Vec<u8>>>,
    mut stop: watch::Receiver<bool>,
) {
    let start = tokio::time::Instant::now();
    let sim0 = lock(&twin).now_us();
    loop {
        let tick = match pace {
            Pace::RealTime(_) => Duration::from_millis(5),
            Pace::Fast => Duration::from_micros(200),
        };
        tokio::select! {
            _ = stop.changed() => break,
            _ = tokio::time::sleep(tick) => {}
        }
        let outs: Vec<Vec<u8>> = {
            let mut t = lock(&twin);
            let target = match pace {
                Pace::RealTime(f) => sim0 + (start.elapsed().as_secs_f64() * f * 1e6) as u64,
                Pace::Fast => t.now_us() + 20_000,
            };
            t.step_until(target);
            (0..writers.len()).map(|d| t.take_serial(d)).collect()
        };
        for (w, b) in writers.iter().zip(outs) {
            if !b.is_empty() {
                let _ = w.try_send(b);
            }
        }
    }
}
