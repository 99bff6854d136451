//! Ingest with the recorder on, on one core: serial bytes of authenticated Telemetry and
//! Heartbeat frames from 100 blimps → frame decode → tag check and replay window → body
//! decode → swarm state, **and** everything the recorder does with each frame (the raw frame
//! record, the decoded JSON, MCAP chunking with zstd, the writes) in the same thread, through
//! [`InlineRecorder`] (exactly what the recorder thread runs). Goal: ≥ 200,000 frames/s.
//!
//! | case | what |
//! |---|---|
//! | `bytes_to_state_and_recording_100_blimps` | the whole path, recorder on |
//! | `recording_only_100_blimps` | the recorder's share alone (frames already opened) |
//! | `live_view/{0,1,5}_clients` | the whole path with the live Foxglove view on and 0, 1 or 5 WebSocket clients subscribed to every channel (they read on other threads; the bench thread pays the fan-out) |
//! | `frames_channel/{json,binary}` | `/mochi/frames` alone through the MCAP writer: the `mochi.Frame` JSON the recorder writes (its encoding shared with the recorder, [`frame_json`]) against the `mochi.frame.v1` binary of `mochi.recording.v1` files; the difference is what the JSON form adds to each frame of the whole path |
//!
//! Times are on-CPU time of the benchmark thread (`/proc/thread-self/schedstat`), as in the
//! ingest bench. Before the benches it prints the **recording size per blimp-hour**: ten
//! simulated minutes of 12 blimps (telemetry 10 Hz with varying values, heartbeat 2 Hz,
//! per-blimp link and the station snapshot at 2 Hz), written to memory and extrapolated;
//! and the same file, and the fixture recording `crates/record/tests/fixtures/f40ad7e-sim4.mcap`
//! (binary frames), each rewritten message by message through the writer with `/mochi/frames`
//! in either form ([`rewrite`]), so the two sizes differ only by the frames' form.
//!
//! `cargo bench -p mochi-station --bench record -- --warm-up-time 1 --measurement-time 3`

mod common;

use std::collections::HashMap;
use std::io::Write;
use std::sync::{Arc, Mutex};

use common::{Lcg, OnCpu, roster};
use criterion::{BatchSize, Criterion, Throughput};
use mochi_api as api;
use mochi_proto::auth::{AuthKey, Key};
use mochi_proto::ids::Mac;
use mochi_proto::radio::Body;
use mochi_record::{ChannelId, FrameRecord, Writer, WriterOptions, mcap, topics};
use mochi_station::config::Timing;
use mochi_station::foxglove::{FoxgloveServer, ServerOptions};
use mochi_station::link::{FrameDir, FrameVerdict, Inbound, RadioRx, RawFrame};
use mochi_station::native::open_frame;
use mochi_station::recorder::{InlineRecorder, Live, StartInfo, frame_json};
use mochi_station::swarm::{Input, SwarmState};

const BLIMPS: u8 = 100;
const FRAMES: usize = 20_000;
const T0: u64 = 1_790_000_000_000_000_000;

/// Telemetry of a flying blimp: values that change every frame, as real ones do.
fn flying(rx: &mut RadioRx, t: f32, noise: &mut Lcg) {
    if let Body::Telemetry(tm) = &mut rx.body {
        tm.height = 1.5 + 0.4 * (0.3 * t).sin() + 0.01 * noise.f();
        tm.vz = 0.12 * (0.3 * t).cos() + 0.01 * noise.f();
        tm.roll = 0.02 * noise.f();
        tm.pitch = 0.02 * noise.f();
        tm.yaw = (0.2 * t) % std::f32::consts::TAU - std::f32::consts::PI;
        tm.yaw_rate = 0.2 + 0.05 * noise.f();
        tm.height_sp = 1.5;
        tm.yaw_sp = tm.yaw + 0.05 * noise.f();
        tm.fx_sp = 0.3 + 0.1 * noise.f();
        tm.motors = [0.4 + 0.1 * noise.f(), 0.4 + 0.1 * noise.f()];
        tm.servos = [0.2 * noise.f(), 0.2 * noise.f()];
    }
}

/// Serial bytes of `frames` frames of `n` flying blimps (1 heartbeat per 5 telemetry frames).
fn stream(key: &Key, n: u8, frames: usize) -> Vec<u8> {
    let mut noise = Lcg(7);
    common::stream(key, n, frames, |rx, k| {
        flying(rx, k as f32 / (10.0 * f32::from(n)), &mut noise)
    })
}

/// Counts bytes, keeps none.
#[derive(Clone, Default)]
struct Count(Arc<Mutex<u64>>);
impl Write for Count {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if let Ok(mut g) = self.0.lock() {
            *g += b.len() as u64;
        }
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Keeps every byte (a file in memory).
#[derive(Clone, Default)]
struct Keep(Arc<Mutex<Vec<u8>>>);
impl Write for Keep {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if let Ok(mut g) = self.0.lock() {
            g.extend_from_slice(b);
        }
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn recorder(n: u8, sink: Count) -> InlineRecorder {
    recorder_live(n, sink, None)
}

fn recorder_live(n: u8, sink: impl Write + Send + 'static, live: Option<Live>) -> InlineRecorder {
    let info = StartInfo {
        version: "bench".into(),
        epoch: 1,
        links: vec!["native:bench".into()],
        roster: roster(n),
    };
    InlineRecorder::with_live(Box::new(sink), WriterOptions::default(), info, T0, live)
        .expect("recorder")
}

/// A Foxglove client that subscribes to every channel advertised and reads everything.
async fn reading_client(addr: std::net::SocketAddr) {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest, http::HeaderValue};
    let Ok(mut req) = format!("ws://{addr}").into_client_request() else {
        return;
    };
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static("foxglove.websocket.v1"),
    );
    let Ok((mut ws, _)) = tokio_tungstenite::connect_async(req).await else {
        return;
    };
    let mut next_sub = 1u64;
    while let Some(Ok(m)) = ws.next().await {
        if let Message::Text(t) = m {
            let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap_or_default();
            if v["op"] == "advertise" {
                let subs: Vec<serde_json::Value> = v["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .map(|c| {
                        next_sub += 1;
                        serde_json::json!({ "id": next_sub, "channelId": c["id"] })
                    })
                    .collect();
                let m = serde_json::json!({ "op": "subscribe", "subscriptions": subs });
                if ws.send(Message::text(m.to_string())).await.is_err() {
                    return;
                }
            }
        }
    }
}

/// The station's receive path with the recorder on: the swarm state and the recorder of `n`
/// blimps, fed one received frame at a time.
struct Ingest<'a> {
    akey: &'a AuthKey,
    state: SwarmState,
    rec: InlineRecorder,
    out: Vec<mochi_station::swarm::Output>,
}

impl<'a> Ingest<'a> {
    fn new(akey: &'a AuthKey, n: u8, sink: impl Write + Send + 'static) -> Self {
        Self::with_live(akey, n, sink, None)
    }

    fn with_live(
        akey: &'a AuthKey,
        n: u8,
        sink: impl Write + Send + 'static,
        live: Option<Live>,
    ) -> Self {
        Ingest {
            akey,
            state: SwarmState::new(roster(n), Timing::default(), 1),
            rec: recorder_live(n, sink, live),
            out: Vec::with_capacity(64),
        }
    }

    /// Ingest one received frame the way the station does with the recorder on; whether it
    /// was accepted.
    fn ingest(
        &mut self,
        windows: &mut mochi_station::native::Windows,
        src: Mac,
        rssi: i8,
        payload: &[u8],
        now_ms: u64,
        t_ns: u64,
    ) -> bool {
        let opened = open_frame(self.akey, 1, windows, src, rssi, payload);
        self.rec.frame(
            t_ns,
            RawFrame {
                link: 0,
                dir: FrameDir::Rx,
                mac: src,
                rssi,
                verdict: if opened.is_ok() {
                    FrameVerdict::Accepted
                } else {
                    FrameVerdict::Rejected(mochi_station::link::Reject::BadTag)
                },
                bytes: payload.to_vec(),
            },
        );
        let Ok(rx) = opened else { return false };
        self.rec.radio(t_ns, rx.clone());
        self.state
            .handle(Input::Link(Inbound::Radio(rx)), now_ms, &mut self.out);
        self.out.clear();
        true
    }
}

/// The two forms `/mochi/frames` takes in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Form {
    /// `mochi.Frame` JSON: what the recorder writes.
    Json,
    /// `mochi.frame.v1` binary: files of the `mochi.recording.v1` layout.
    Binary,
}

impl Form {
    fn name(self) -> &'static str {
        match self {
            Form::Json => "json",
            Form::Binary => "binary",
        }
    }

    /// The `/mochi/frames` channel of this form in `w`.
    fn channel<W: Write>(self, w: &mut Writer<W>) -> ChannelId {
        match self {
            Form::Json => w.frame_channel(),
            Form::Binary => w.channel(topics::FRAMES, topics::ENCODING_FRAME, "", "", &[]),
        }
        .expect("frames channel")
    }

    /// Encodes `f` into `out` in this form; its MCAP sequence (the radio header's `seq`).
    fn encode(self, out: &mut Vec<u8>, f: &FrameRecord) -> Option<u32> {
        out.clear();
        match self {
            Form::Json => frame_json(out, f.dir, f.link, f.mac, f.rssi, f.verdict, &f.payload)
                .expect("frame json"),
            Form::Binary => {
                f.encode_into(out);
                mochi_proto::auth::peek_header(&f.payload)
                    .ok()
                    .map(|h| u32::from(h.seq))
            }
        }
    }
}

/// The received `payload` from `src` as the frame record the recorder writes.
fn received(src: Mac, rssi: i8, payload: &[u8]) -> FrameRecord {
    FrameRecord {
        dir: mochi_record::FrameDir::Rx,
        link: 0,
        mac: src.0,
        rssi,
        verdict: mochi_record::FrameVerdict::Accepted,
        payload: payload.to_vec(),
    }
}

/// The size of the MCAP file `file` rewritten through the writer (default options, as the
/// recorder's), every message as it is except `/mochi/frames`, decoded from either form
/// and written in `form`; its `/mochi/frames` message count. Metadata is not copied.
fn rewrite(file: &[u8], form: Form) -> (u64, u64) {
    let mut w = Writer::new(Count::default(), WriterOptions::default()).expect("writer");
    let mut channels: HashMap<u16, ChannelId> = HashMap::new();
    let mut buf = Vec::new();
    let mut frames = 0;
    for m in mcap::MessageStream::new(file).expect("mcap") {
        let m = m.expect("message");
        let t = m.log_time;
        if m.channel.topic == topics::FRAMES {
            let c = *channels
                .entry(m.channel.id)
                .or_insert_with(|| form.channel(&mut w));
            let f = FrameRecord::decode(&m.data).expect("frame record");
            let seq = form.encode(&mut buf, &f);
            w.write(c, t, seq.or(Some(m.sequence)), &buf)
                .expect("write");
            frames += 1;
        } else {
            let c = *channels.entry(m.channel.id).or_insert_with(|| {
                let (name, enc, data) = match &m.channel.schema {
                    Some(s) => (s.name.as_str(), s.encoding.as_str(), &s.data[..]),
                    None => ("", "", &[][..]),
                };
                w.channel(
                    &m.channel.topic,
                    &m.channel.message_encoding,
                    name,
                    enc,
                    data,
                )
                .expect("channel")
            });
            w.write(c, t, Some(m.sequence), &m.data).expect("write");
        }
    }
    let (_, fin) = w.finish().expect("finish");
    (fin.bytes, frames)
}

/// Prints the fixture recording's size with its frames in each form (see the module docs).
fn fixture_sizes() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../crates/record/tests/fixtures/f40ad7e-sim4.mcap"
    );
    let Ok(file) = std::fs::read(path) else {
        println!("fixture sizes: no {path} in this checkout");
        return;
    };
    let (binary, frames) = rewrite(&file, Form::Binary);
    let (json, _) = rewrite(&file, Form::Json);
    println!(
        "fixture f40ad7e-sim4.mcap ({} bytes as recorded, {frames} frames): rewritten with binary frames {binary} bytes, with JSON frames {json} bytes (+{:.1} %)",
        file.len(),
        100.0 * (json as f64 / binary as f64 - 1.0)
    );
}

/// Prints the recording size of a blimp-hour (see the module docs).
fn size_per_blimp_hour() {
    const N: u8 = 12;
    const MINUTES: u64 = 10;
    let key = Key::new([3; 32]);
    let akey = key.keyed();
    // 12 blimps × 12 frames/s (10 telemetry + 2 heartbeat) × 600 s.
    let frames = usize::from(N) * 12 * 60 * MINUTES as usize;
    let bytes = stream(&key, N, frames);
    let sink = Keep::default();
    let mut st = Ingest::new(&akey, N, sink.clone());
    let mut windows = HashMap::new();
    let mut k = 0u64;
    let per_frame_ns = 1_000_000_000 / (u64::from(N) * 12);
    let mut next_snap = T0;
    common::each_received(&bytes, |src, rssi, payload| {
        let t = T0 + k * per_frame_ns;
        k += 1;
        let now_ms = (t - T0) / 1_000_000;
        st.ingest(&mut windows, src, rssi, &payload, now_ms, t);
        if t >= next_snap {
            next_snap += 500_000_000;
            let mut s: api::SwarmSnapshot = st.state.snapshot(now_ms);
            s.wall_ms = t / 1_000_000;
            st.rec.snapshot(t, Arc::new(s));
        }
        st.rec.tick(t);
    });
    let st = st.rec.finish();
    let file = sink.0.lock().map(|g| g.clone()).unwrap_or_default();
    let total = file.len() as u64;
    let hours = MINUTES as f64 / 60.0 * f64::from(N);
    let per_hour = |bytes: u64| bytes as f64 / hours / 1e6;
    println!(
        "recording size: {total} bytes for {N} blimps × {MINUTES} min ({} messages) = {:.1} MB per blimp-hour (state {})",
        st.messages,
        per_hour(total),
        st.state
    );
    let (json, _) = rewrite(&file, Form::Json);
    let (binary, frames) = rewrite(&file, Form::Binary);
    println!(
        "the same messages rewritten ({frames} frames): JSON frames {:.2} MB per blimp-hour, binary frames {:.2} MB per blimp-hour (+{:.1} %)",
        per_hour(json),
        per_hour(binary),
        100.0 * (json as f64 / binary as f64 - 1.0)
    );
}

fn bench(c: &mut Criterion<OnCpu>) {
    size_per_blimp_hour();
    fixture_sizes();
    let key = Key::new([3; 32]);
    let akey: AuthKey = key.keyed();
    let bytes = stream(&key, BLIMPS, FRAMES);
    let mut g = c.benchmark_group("record");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("bytes_to_state_and_recording_100_blimps", |bch| {
        let mut st = Ingest::new(&akey, BLIMPS, Count::default());
        let mut k = 0u64;
        bch.iter_batched(
            HashMap::new,
            |mut windows| {
                let mut accepted = 0usize;
                common::each_received(&bytes, |src, rssi, payload| {
                    k += 1;
                    // 1,200 frames/s of simulated time: a flush every 1,200 frames.
                    let t = T0 + k * 833_333;
                    if st.ingest(&mut windows, src, rssi, &payload, k / 100, t) {
                        accepted += 1;
                    }
                    st.rec.tick(t);
                });
                assert_eq!(accepted, FRAMES);
            },
            BatchSize::LargeInput,
        )
    });
    // The recorder's share alone, on frames already opened.
    let mut windows = HashMap::new();
    let mut opened: Vec<(RawFrame, RadioRx)> = Vec::with_capacity(FRAMES);
    common::each_received(&bytes, |src, rssi, payload| {
        if let Ok(rx) = open_frame(&akey, 1, &mut windows, src, rssi, &payload) {
            let raw = RawFrame {
                link: 0,
                dir: FrameDir::Rx,
                mac: src,
                rssi,
                verdict: FrameVerdict::Accepted,
                bytes: payload.to_vec(),
            };
            opened.push((raw, rx));
        }
    });
    assert_eq!(opened.len(), FRAMES);
    g.bench_function("recording_only_100_blimps", |bch| {
        let mut rec = recorder(BLIMPS, Count::default());
        let mut k = 0u64;
        bch.iter_batched(
            || opened.clone(),
            |fs| {
                for (raw, rx) in fs {
                    k += 1;
                    let t = T0 + k * 833_333;
                    rec.frame(t, raw);
                    rec.radio(t, rx);
                    rec.tick(t);
                }
            },
            BatchSize::LargeInput,
        )
    });
    // `/mochi/frames` alone, in each form.
    let records: Vec<FrameRecord> = opened
        .iter()
        .map(|(raw, _)| received(raw.mac, raw.rssi, &raw.bytes))
        .collect();
    for form in [Form::Json, Form::Binary] {
        let mut w = Writer::new(Count::default(), WriterOptions::default()).expect("writer");
        let c = form.channel(&mut w);
        let mut buf = Vec::with_capacity(512);
        let mut k = 0u64;
        g.bench_function(format!("frames_channel/{}", form.name()), |bch| {
            bch.iter(|| {
                for f in &records {
                    k += 1;
                    let seq = form.encode(&mut buf, f);
                    w.write(c, T0 + k * 833_333, seq, &buf).expect("write");
                }
            })
        });
    }
    // The live view: a server and 0, 1 or 5 reading clients on a runtime of their own.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .expect("runtime");
    for clients in [0usize, 1, 5] {
        let srv = rt
            .block_on(FoxgloveServer::start(
                "127.0.0.1:0".parse().expect("addr"),
                ServerOptions::default(),
            ))
            .expect("server");
        let mut st = Ingest::with_live(&akey, BLIMPS, Count::default(), Some(srv.live()));
        for _ in 0..clients {
            rt.spawn(reading_client(srv.local_addr()));
        }
        let live = srv.live();
        while live.0.status().clients < clients as u64 {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let mut k = 0u64;
        g.bench_function(format!("live_view/{clients}_clients"), |bch| {
            bch.iter_batched(
                HashMap::new,
                |mut windows| {
                    common::each_received(&bytes, |src, rssi, payload| {
                        k += 1;
                        let t = T0 + k * 833_333;
                        st.ingest(&mut windows, src, rssi, &payload, k / 100, t);
                        st.rec.tick(t);
                    });
                },
                BatchSize::LargeInput,
            )
        });
        let s = live.0.status();
        println!(
            "live view, {clients} clients: {} subscriptions, {} sent, {} dropped",
            s.subscriptions, s.sent, s.dropped
        );
    }
    g.finish();
}

fn main() {
    common::main_on_cpu(bench);
}
