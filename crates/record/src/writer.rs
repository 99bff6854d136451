//! The MCAP writer of a recording: zstd chunks, a flush about every second, byte and message
//! counts, and a sticky failure state (after one write error nothing more is written).
//!
//! Sans-IO in time: every call takes the time (ns since the Unix epoch) from the caller, and
//! [`Writer::tick`] flushes when the flush period has passed. A flush closes the current
//! chunk and writes it whole, so after a crash the file reads up to the last flush.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use mcap::records::MessageHeader;
use mcap::write::NoSeek;
use serde::Serialize;
use thiserror::Error;

use crate::topics;

/// A channel of a [`Writer`].
pub type ChannelId = u16;

/// Why recording failed.
#[derive(Debug, Error)]
pub enum RecordError {
    /// The MCAP layer (or the disk below it) failed.
    #[error("recording write failed: {}", chain(.0))]
    Mcap(#[from] mcap::McapError),
    /// An earlier error stopped this writer.
    #[error("recording stopped after an earlier error")]
    Stopped,
    /// The writer was already finished.
    #[error("recording already finished")]
    Finished,
    /// A message did not serialise.
    #[error("cannot serialise a message: {0}")]
    Json(#[from] serde_json::Error),
}

/// An error and its causes, `a: b: c`.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cur = c.source();
    }
    s
}

/// Settings of a [`Writer`].
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// Flush period, ns (default 1 s).
    pub flush_every_ns: u64,
    /// zstd level (default 1: the fastest; 0 means the library default, 3).
    pub compression_level: u32,
    /// Chunk size before compression at which a chunk closes early, bytes.
    pub chunk_size: u64,
    /// The `library` field of the MCAP header.
    pub library: String,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            flush_every_ns: 1_000_000_000,
            compression_level: 1,
            chunk_size: 4 * 1024 * 1024,
            library: format!("mochi-record {}", env!("CARGO_PKG_VERSION")),
        }
    }
}

/// Counts the bytes that reach the sink.
struct Counting<W> {
    inner: W,
    bytes: Arc<AtomicU64>,
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// A channel as every sink of a recording sees it: topic, message encoding and schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Topic.
    pub topic: String,
    /// Message encoding (`json`).
    pub message_encoding: String,
    /// Schema name (`foxglove.Log`, `mochi.Telemetry`, …).
    pub schema_name: String,
    /// Schema encoding (`jsonschema`).
    pub schema_encoding: String,
    /// Schema text.
    pub schema: String,
}

impl ChannelSpec {
    /// A JSON channel with its JSON Schema.
    pub fn json(topic: &str, schema_name: &str, schema: impl Into<String>) -> ChannelSpec {
        ChannelSpec {
            topic: topic.into(),
            message_encoding: topics::ENCODING_JSON.into(),
            schema_name: schema_name.into(),
            schema_encoding: topics::SCHEMA_ENCODING_JSONSCHEMA.into(),
            schema: schema.into(),
        }
    }

    /// [`topics::FRAMES`]: `mochi.Frame` JSON.
    pub fn frames() -> ChannelSpec {
        Self::json(
            topics::FRAMES,
            topics::SCHEMA_FRAME,
            crate::schemas::frame(),
        )
    }
}

/// What [`Writer::finish`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Finished {
    /// Messages written.
    pub messages: u64,
    /// Bytes of the file.
    pub bytes: u64,
}

/// An MCAP recording being written to `W` (see the module docs).
pub struct Writer<W: Write> {
    mcap: Option<mcap::Writer<NoSeek<Counting<W>>>>,
    bytes: Arc<AtomicU64>,
    messages: u64,
    last_flush_ns: Option<u64>,
    flush_every_ns: u64,
    schemas: HashMap<String, u16>,
    topics: HashMap<String, ChannelId>,
    seqs: HashMap<ChannelId, u32>,
    failed: bool,
    buf: Vec<u8>,
}

impl<W: Write> Writer<W> {
    /// Starts a recording on `sink` (writes the magic and the header).
    pub fn new(sink: W, opts: WriterOptions) -> Result<Self, RecordError> {
        let bytes = Arc::new(AtomicU64::new(0));
        let counting = Counting {
            inner: sink,
            bytes: bytes.clone(),
        };
        let mcap = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(opts.compression_level)
            .compression_threads(0)
            .chunk_size(Some(opts.chunk_size))
            // No message indexes: the `mcap` writer keeps each chunk's index in memory until
            // the summary, and with them that index holds an offset per channel in the chunk
            // (hundreds with a hundred blimps, one chunk a second): memory that grows with
            // the recording's length. Readers find messages by the chunk index (time) and
            // read a chunk whole (one second of data).
            .emit_message_indexes(false)
            .disable_seeking(true)
            .library(opts.library.clone())
            .profile("")
            .create(NoSeek::new(counting))?;
        Ok(Writer {
            mcap: Some(mcap),
            bytes,
            messages: 0,
            last_flush_ns: None,
            flush_every_ns: opts.flush_every_ns.max(1),
            schemas: HashMap::new(),
            topics: HashMap::new(),
            seqs: HashMap::new(),
            failed: false,
            buf: Vec::with_capacity(1024),
        })
    }

    fn mcap(&mut self) -> Result<&mut mcap::Writer<NoSeek<Counting<W>>>, RecordError> {
        if self.failed {
            return Err(RecordError::Stopped);
        }
        self.mcap.as_mut().ok_or(RecordError::Finished)
    }

    fn guard<T>(&mut self, r: Result<T, mcap::McapError>) -> Result<T, RecordError> {
        if r.is_err() {
            self.failed = true;
        }
        Ok(r?)
    }

    /// The channel of `topic`, adding it with its schema on first use. `schema_encoding` empty
    /// means schema-less (then `schema_name` and `schema_data` are ignored).
    pub fn channel(
        &mut self,
        topic: &str,
        message_encoding: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema_data: &[u8],
    ) -> Result<ChannelId, RecordError> {
        if let Some(&id) = self.topics.get(topic) {
            return Ok(id);
        }
        let schema_id = if schema_encoding.is_empty() {
            0
        } else if let Some(&id) = self.schemas.get(schema_name) {
            id
        } else {
            let r = self
                .mcap()?
                .add_schema(schema_name, schema_encoding, schema_data);
            let id = self.guard(r)?;
            self.schemas.insert(schema_name.to_string(), id);
            id
        };
        let r = self
            .mcap()?
            .add_channel(schema_id, topic, message_encoding, &BTreeMap::new());
        let id = self.guard(r)?;
        self.topics.insert(topic.to_string(), id);
        Ok(id)
    }

    /// A JSON channel with a JSON Schema (see [`crate::schemas`]).
    pub fn json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema_json: &str,
    ) -> Result<ChannelId, RecordError> {
        self.channel(
            topic,
            topics::ENCODING_JSON,
            schema_name,
            topics::SCHEMA_ENCODING_JSONSCHEMA,
            schema_json.as_bytes(),
        )
    }

    /// The channel of a [`ChannelSpec`].
    pub fn add(&mut self, spec: &ChannelSpec) -> Result<ChannelId, RecordError> {
        self.channel(
            &spec.topic,
            &spec.message_encoding,
            &spec.schema_name,
            &spec.schema_encoding,
            spec.schema.as_bytes(),
        )
    }

    /// The raw-frame channel [`topics::FRAMES`] (`mochi.Frame` JSON).
    pub fn frame_channel(&mut self) -> Result<ChannelId, RecordError> {
        self.add(&ChannelSpec::frames())
    }

    /// The channel already added for `topic`.
    pub fn channel_of(&self, topic: &str) -> Option<ChannelId> {
        self.topics.get(topic).copied()
    }

    /// Writes one message at `t_ns` with `sequence` (`None`: a per-channel counter).
    pub fn write(
        &mut self,
        channel: ChannelId,
        t_ns: u64,
        sequence: Option<u32>,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let sequence = match sequence {
            Some(s) => s,
            None => {
                let s = self.seqs.entry(channel).or_insert(0);
                *s = s.wrapping_add(1);
                *s
            }
        };
        let header = MessageHeader {
            channel_id: channel,
            sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        let r = self.mcap()?.write_to_known_channel(&header, data);
        self.guard(r)?;
        self.messages += 1;
        self.tick(t_ns)
    }

    /// Serialises `value` as JSON and writes it.
    pub fn write_json<T: Serialize + ?Sized>(
        &mut self,
        channel: ChannelId,
        t_ns: u64,
        sequence: Option<u32>,
        value: &T,
    ) -> Result<(), RecordError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        let r = serde_json::to_writer(&mut buf, value);
        let out = match r {
            Ok(()) => self.write(channel, t_ns, sequence, &buf),
            Err(e) => Err(e.into()),
        };
        self.buf = buf;
        out
    }

    /// Writes a metadata record (closes the current chunk first).
    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        let m = mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries,
        };
        let r = self.mcap()?.write_metadata(&m);
        self.guard(r)
    }

    /// Flushes when the flush period has passed since the last flush (the first call only
    /// starts the clock).
    pub fn tick(&mut self, now_ns: u64) -> Result<(), RecordError> {
        match self.last_flush_ns {
            None => {
                self.last_flush_ns = Some(now_ns);
                Ok(())
            }
            Some(t) if now_ns.saturating_sub(t) >= self.flush_every_ns => {
                self.last_flush_ns = Some(now_ns);
                self.flush()
            }
            Some(_) => Ok(()),
        }
    }

    /// Closes the current chunk and flushes the sink: everything so far is readable.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        let r = self.mcap()?.flush();
        self.guard(r)
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Bytes that reached the sink so far.
    pub fn bytes(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }

    /// Whether a write error stopped this writer.
    pub fn failed(&self) -> bool {
        self.failed
    }

    /// Writes the summary (index, statistics) and the footer, flushes, and gives the sink back.
    pub fn finish(mut self) -> Result<(W, Finished), RecordError> {
        if self.failed {
            return Err(RecordError::Stopped);
        }
        let mut mcap = self.mcap.take().ok_or(RecordError::Finished)?;
        let r = mcap.finish();
        if let Err(e) = r {
            // Give the sink back without trying again on drop.
            drop(mcap.into_inner());
            return Err(e.into());
        }
        let mut sink = mcap.into_inner().into_inner();
        sink.flush().map_err(mcap::McapError::from)?;
        let bytes = self.bytes();
        Ok((
            sink.inner,
            Finished {
                messages: self.messages,
                bytes,
            },
        ))
    }

    /// Abandons the recording without a summary (after a failure): the sink is dropped.
    pub fn abandon(mut self) {
        if let Some(m) = self.mcap.take() {
            drop(m.into_inner());
        }
    }
}

impl<W: Write> Drop for Writer<W> {
    fn drop(&mut self) {
        // A failed writer must not retry on drop (the mcap writer would try to finish).
        if self.failed
            && let Some(m) = self.mcap.take()
        {
            drop(m.into_inner());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{FrameDir, FrameRecord, FrameVerdict};

    /// A sink that fails once `limit` bytes were written.
    struct Failing {
        data: Vec<u8>,
        limit: usize,
    }
    impl Write for Failing {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.data.len() + buf.len() > self.limit {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::StorageFull,
                    "disk full",
                ));
            }
            self.data.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn frame(i: u8) -> FrameRecord {
        FrameRecord {
            dir: FrameDir::Rx,
            link: 0,
            mac: [2, 0, 0, 0, 0, i],
            rssi: -50,
            verdict: FrameVerdict::Accepted,
            payload: vec![i; 40],
        }
    }

    #[test]
    fn a_long_recording_of_many_channels_keeps_no_index_per_channel_per_chunk() {
        // 500 channels (a hundred blimps) and a chunk a second for 200 s: the summary's chunk
        // indexes (what the writer keeps in memory until it finishes) carry no per-channel
        // offsets, and every message still reads back on its channel.
        let mut w = Writer::new(Vec::new(), WriterOptions::default()).unwrap();
        let chans: Vec<ChannelId> = (0..500)
            .map(|k| {
                w.json_channel(&format!("/blimp/b{k}/telemetry"), "t", "{}")
                    .unwrap()
            })
            .collect();
        let t0 = 1_700_000_000_000_000_000u64;
        for s in 0..200u64 {
            for (k, c) in chans.iter().enumerate() {
                let t = t0 + s * 1_000_000_000 + k as u64;
                w.write_json(*c, t, None, &serde_json::json!({ "k": k, "s": s }))
                    .unwrap();
            }
            w.tick(t0 + s * 1_000_000_000 + 999_000_000).unwrap();
        }
        let (bytes, fin) = w.finish().unwrap();
        assert_eq!(fin.messages, 500 * 200);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(
            summary.chunk_indexes.len() >= 199,
            "{}",
            summary.chunk_indexes.len()
        );
        assert!(
            summary
                .chunk_indexes
                .iter()
                .all(|c| c.message_index_offsets.is_empty()),
            "per-channel offsets kept for every chunk"
        );
        let mut seen = vec![0u32; 500];
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let k = v["k"].as_u64().unwrap() as usize;
            assert_eq!(m.channel.topic, format!("/blimp/b{k}/telemetry"));
            seen[k] += 1;
        }
        assert!(seen.iter().all(|n| *n == 200));
    }

    #[test]
    fn finished_file_has_summary_channels_and_metadata() {
        let mut w = Writer::new(Vec::new(), WriterOptions::default()).unwrap();
        let f = w.frame_channel().unwrap();
        let log = w
            .json_channel(topics::EVENTS, topics::SCHEMA_LOG, crate::schemas::LOG)
            .unwrap();
        assert_eq!(w.frame_channel().unwrap(), f);
        for i in 0..100u8 {
            let t = 1_700_000_000_000_000_000 + u64::from(i) * 50_000_000;
            w.write(
                f,
                t,
                Some(u32::from(i) + 7),
                &serde_json::to_vec(&frame(i).to_json(None)).unwrap(),
            )
            .unwrap();
        }
        w.write_json(
            log,
            1_700_000_000_000_000_000,
            None,
            &serde_json::json!({"message": "hi"}),
        )
        .unwrap();
        w.metadata("station", [("version".to_string(), "1".to_string())].into())
            .unwrap();
        let (bytes, fin) = w.finish().unwrap();
        assert_eq!(fin.messages, 101);
        assert_eq!(fin.bytes, bytes.len() as u64);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.stats.as_ref().unwrap().message_count, 101);
        assert!(!summary.chunk_indexes.is_empty());
        let topics_seen: Vec<_> = summary.channels.values().map(|c| c.topic.clone()).collect();
        assert!(topics_seen.contains(&topics::FRAMES.to_string()));
        let mut n = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == topics::FRAMES {
                assert_eq!(m.channel.message_encoding, topics::ENCODING_JSON);
                assert_eq!(
                    m.channel.schema.as_ref().map(|s| s.name.as_str()),
                    Some(topics::SCHEMA_FRAME)
                );
                let rec = FrameRecord::decode(&m.data).unwrap();
                assert_eq!(rec, frame(n));
                assert_eq!(m.sequence, u32::from(n) + 7);
                n += 1;
            } else {
                let schema = m.channel.schema.as_ref().unwrap();
                assert_eq!(schema.name, topics::SCHEMA_LOG);
                assert_eq!(schema.encoding, "jsonschema");
            }
        }
        assert_eq!(n, 100);
    }

    #[test]
    fn flushes_once_a_second_of_log_time() {
        let mut w = Writer::new(Vec::new(), WriterOptions::default()).unwrap();
        let f = w.frame_channel().unwrap();
        let t0 = 1_000_000_000_000u64;
        // 3.5 s of frames at 100 Hz: flushes at 1, 2, 3 s.
        for i in 0..350u64 {
            w.write(f, t0 + i * 10_000_000, None, &frame(1).encode())
                .unwrap();
        }
        let mcap = w.mcap.take().unwrap();
        let bytes = mcap.into_inner().into_inner().inner;
        // Three complete chunks readable (each flush follows the message that crossed the
        // second, so 0..=300), then the file just ends.
        let mut n = 0;
        let mut err = false;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            match m {
                Ok(_) => {
                    assert!(!err);
                    n += 1
                }
                Err(_) => {
                    err = true;
                    break;
                }
            }
        }
        assert!(err, "an unfinished file ends in an error");
        assert_eq!(n, 301, "the messages of the three flushed seconds");
    }

    #[test]
    fn a_write_error_stops_the_writer_for_good() {
        let sink = Failing {
            data: Vec::new(),
            limit: 3000,
        };
        let mut w = Writer::new(sink, WriterOptions::default()).unwrap();
        let f = w.frame_channel().unwrap();
        let mut first_err = None;
        for i in 0..10_000u64 {
            if let Err(e) = w.write(f, i * 10_000_000, None, &frame(3).encode()) {
                first_err = Some((i, e));
                break;
            }
        }
        let (i, e) = first_err.expect("the disk fills up");
        assert!(i > 10, "{i}");
        assert!(e.to_string().contains("disk full"), "{e}");
        assert!(w.failed());
        assert!(matches!(
            w.write(f, 0, None, b"x"),
            Err(RecordError::Stopped)
        ));
        assert!(matches!(w.flush(), Err(RecordError::Stopped)));
        assert!(w.bytes() <= 3000);
        // Dropping a failed writer neither panics nor retries.
        drop(w);
    }
}
