//! The measurements both latency benches take: this crate's `latency` (the fake swarm) and the
//! cli's `pty_latency` (the twin over a real pty, through a `#[path]` module). Manual-switch
//! latency from the `manual.take` request to the first Control frame for that blimp seen at
//! the dongle, in-process and through the API socket; reconnect time after an unplug; the
//! number of blimps heard; percentiles. Depends only on `mochi-station`, `mochi-api`,
//! `mochi-proto` and `tokio`, which both crates have.
#![allow(dead_code)]

use std::future::Future;
use std::time::{Duration, Instant};

use mochi_api::Client;
use mochi_proto::ids::Mac;
use mochi_station::StationHandle;
use mochi_station::swarm::{ClientId, Command, parse_mode};
use tokio::sync::mpsc;

/// Runs `f` to its end on a tokio runtime with two worker threads (the benches' `main`).
pub fn block_on<F: Future>(f: F) -> F::Output {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("a tokio runtime")
        .block_on(f)
}

/// Control frames on their way to the dongle: (destination, when they were seen).
pub type Seen = mpsc::UnboundedReceiver<(Mac, Instant)>;

/// The `p` quantile (0…1) of `v` (sorted in place).
pub fn pct(v: &mut [Duration], p: f64) -> Duration {
    v.sort();
    v[((v.len() as f64 - 1.0) * p).round() as usize]
}

/// Names of the blimps the station reports online.
pub async fn online(h: &StationHandle, me: ClientId) -> Vec<String> {
    let s = h.request(me, Command::Snapshot).await.expect("snapshot");
    s["blimps"]
        .as_array()
        .map(|b| {
            b.iter()
                .filter(|x| x["online"] == true)
                .filter_map(|x| Some(x["name"].as_str()?.to_string()))
                .collect()
        })
        .unwrap_or_default()
}

/// Polls every `every` until `n` blimps are online or `within` has passed; how many are.
pub async fn wait_online(
    h: &StationHandle,
    me: ClientId,
    n: usize,
    every: Duration,
    within: Duration,
) -> usize {
    let t = Instant::now();
    loop {
        let heard = online(h, me).await.len();
        if heard >= n || t.elapsed() >= within {
            return heard;
        }
        tokio::time::sleep(every).await;
    }
}

/// When the first frame the tap reports to `mac` (a Control or EStop frame) is seen, waiting
/// at most `within` (`None`: not seen).
pub async fn control_to(seen: &mut Seen, mac: Mac, within: Duration) -> Option<Instant> {
    tokio::time::timeout(within, async {
        loop {
            match seen.recv().await {
                Some((m, t)) if m == mac => break Some(t),
                Some(_) => continue,
                None => break None,
            }
        }
    })
    .await
    .ok()
    .flatten()
}

/// `samples` manual switches, round-robin over `blimps` (name, MAC): `take(name)` is started
/// and timed to the first Control frame to that blimp (a switch not seen within `within` is
/// left out); then `release(name)` hands it back.
async fn switches<T, R>(
    blimps: &[(String, Mac)],
    samples: usize,
    seen: &mut Seen,
    within: Duration,
    mut take: impl FnMut(String) -> T,
    mut release: impl FnMut(String) -> R,
) -> Vec<Duration>
where
    T: Future + Send + 'static,
    T::Output: Send + 'static,
    R: Future,
{
    let mut lat = Vec::with_capacity(samples);
    for k in 0..samples {
        let (name, mac) = &blimps[k % blimps.len()];
        while seen.try_recv().is_ok() {}
        let t0 = Instant::now();
        let taken = tokio::spawn(take(name.clone()));
        if let Some(t) = control_to(seen, *mac, within).await {
            lat.push(t - t0);
        }
        let _ = taken.await;
        release(name.clone()).await;
    }
    lat
}

/// Manual-switch latencies through `StationHandle::request` (see [`switches`]).
pub async fn switch_in_process(
    h: &StationHandle,
    me: ClientId,
    blimps: &[(String, Mac)],
    samples: usize,
    seen: &mut Seen,
    within: Duration,
) -> Vec<Duration> {
    let auto = parse_mode("auto").expect("mode");
    let take = |blimp| {
        let h = h.clone();
        async move { h.request(me, Command::ManualTake { blimp }).await }
    };
    let release = |blimp| async move {
        let _ = h
            .request(me, Command::ManualRelease { blimp, mode: auto })
            .await;
    };
    switches(blimps, samples, seen, within, take, release).await
}

/// Manual-switch latencies through the API socket with the async client (see [`switches`]).
pub async fn switch_over_socket(
    c: &Client,
    blimps: &[(String, Mac)],
    samples: usize,
    seen: &mut Seen,
    within: Duration,
) -> Vec<Duration> {
    let take = |blimp: String| {
        let c = c.clone();
        async move { c.take_manual(&blimp).await.is_ok() }
    };
    let release = |blimp: String| async move {
        let _ = c.release_manual(&blimp, Some(mochi_api::Mode::Auto)).await;
    };
    switches(blimps, samples, seen, within, take, release).await
}

/// `times` unplugs by `unplug()`, each timed to the station's next `link_up` event (one not
/// seen within `within` is left out), `pause` apart.
pub async fn reconnects<F: Future<Output = ()>>(
    h: &StationHandle,
    times: usize,
    within: Duration,
    pause: Duration,
    mut unplug: impl FnMut() -> F,
) -> Vec<Duration> {
    let mut ev = h.events();
    let mut rec = Vec::with_capacity(times);
    for _ in 0..times {
        while ev.try_recv().is_ok() {}
        let t0 = Instant::now();
        unplug().await;
        let up = tokio::time::timeout(within, async {
            loop {
                match ev.recv().await {
                    Ok(e) if e.kind == "link_up" => break true,
                    Ok(_) => continue,
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(_) => break false,
                }
            }
        })
        .await;
        if up == Ok(true) {
            rec.push(t0.elapsed());
        }
        tokio::time::sleep(pause).await;
    }
    rec
}
