//! Reading recordings: open a file, its time range, channels and metadata; seek by log time;
//! iterate messages from a time `T` in log-time order.
//!
//! A finished file is opened through its summary (chunk indexes, channels, metadata indexes):
//! a few small reads at the end of the file, whatever its length. A file that was never
//! finished (the writer was killed) has no summary: [`Recording::open`] then builds the same
//! chunk index by one linear scan of the record headers, without decompressing anything,
//! and stops cleanly at the first record that is cut or still carries the writer's
//! placeholder length (the chunk being written when the writer died). That torn end is the
//! expected end of such a file; [`Recording::torn`] says where and why, and everything before
//! it is readable. Channels of an unfinished file are found in the chunks themselves, lazily:
//! a message of a channel not seen yet makes the reader look through the earlier chunks (in
//! file order) until the channel's record is found.
//!
//! A file that is not a recording is refused at [`Recording::open`]: it must start with the
//! MCAP magic followed by a complete header record ([`ReadError::NotMcap`],
//! [`ReadError::NotRecording`]).
//!
//! Damage inside the readable part (a chunk that does not decompress or parse, an invalid
//! record in the middle of an unfinished file) is skipped, never hidden: every damaged part
//! met while reading is kept in [`Recording::damage`] with its offset, size and time span,
//! and [`Recording::check`] reads every chunk once to list them all up front. Replay and
//! export report the same list.
//!
//! Reads are positional (`pread`), so a [`Recording`] never holds the whole file in memory:
//! at most one decompressed chunk per chunk that overlaps the current read position.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashSet};
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use mcap::records::{self, Record, op};
use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use thiserror::Error;

/// The MCAP magic that starts (and ends) every file.
pub const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n'];

/// Why a recording could not be read.
#[derive(Debug, Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// Cause.
        cause: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{0}: not an MCAP file (no MCAP magic at the start)")]
    NotMcap(String),
    /// The file starts with the MCAP magic but no complete header record follows it.
    #[error("{path}: not an MCAP recording: {why}")]
    NotRecording {
        /// The file.
        path: String,
        /// What is missing.
        why: String,
    },
    /// A record inside the readable part is damaged.
    #[error("{path}: {what}")]
    Damaged {
        /// The file.
        path: String,
        /// What is wrong, with its offset.
        what: String,
    },
}

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id in the file.
    pub id: u16,
    /// Topic, e.g. `/blimp/mochi-01/telemetry`.
    pub topic: String,
    /// Message encoding, e.g. `json` or `mochi.frame.v1`.
    pub message_encoding: String,
    /// Schema name (`None`: schema-less).
    pub schema_name: Option<String>,
    /// Schema encoding, e.g. `jsonschema`.
    pub schema_encoding: Option<String>,
}

/// One metadata record (e.g. `roster`, `station`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MetadataRecord {
    /// Its name.
    pub name: String,
    /// Its key/value pairs.
    pub values: BTreeMap<String, String>,
}

/// One message, owned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    /// Channel id (see [`Recording::channel`]).
    pub channel: u16,
    /// The writer's sequence number.
    pub sequence: u32,
    /// Log time, ns since the Unix epoch.
    pub log_time: u64,
    /// Publish time, ns since the Unix epoch.
    pub publish_time: u64,
    /// Payload.
    pub data: Vec<u8>,
}

/// Where a chunk sits in the file and what time it covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkInfo {
    /// Offset of the chunk record (its opcode byte).
    pub offset: u64,
    /// Length of the whole record (opcode, length and body).
    pub length: u64,
    /// Earliest log time inside, ns.
    pub start_ns: u64,
    /// Latest log time inside, ns.
    pub end_ns: u64,
}

/// A damaged part of a recording, skipped by every reader.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Offset of the damaged record, bytes.
    pub offset: u64,
    /// Bytes lost from there.
    pub length: u64,
    /// The log times it covers, ns from the start of the recording (from the chunk index;
    /// `None` when the damage is outside any indexed chunk).
    pub span_ns: Option<(u64, u64)>,
    /// What is wrong.
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "offset {}: {} bytes skipped", self.offset, self.length)?;
        if let Some((a, b)) = self.span_ns {
            write!(
                f,
                " (messages {:.3} s to {:.3} s)",
                a as f64 / 1e9,
                b as f64 / 1e9
            )?;
        }
        write!(f, ": {}", self.what)
    }
}

/// How the chunk index of a recording was obtained.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum IndexSource {
    /// From the file's summary (a finished file).
    Summary,
    /// From one linear scan of the record headers (a file that was never finished).
    LinearScan,
}

/// An open recording (see the module docs).
#[derive(Debug)]
pub struct Recording {
    path: PathBuf,
    file: File,
    file_len: u64,
    /// Chunks in file order.
    chunks: Vec<ChunkInfo>,
    /// Messages found outside chunks (unchunked writers), in file order.
    loose: Vec<Message>,
    channels: BTreeMap<u16, ChannelInfo>,
    schemas: BTreeMap<u16, (String, String)>,
    /// Chunks (in file order) already searched for channel records.
    channel_scan: usize,
    metadata: Vec<MetadataRecord>,
    source: IndexSource,
    torn: Option<String>,
    /// Damaged parts met so far, in the order found.
    damage: Vec<Damage>,
    message_count: Option<u64>,
    start_ns: u64,
    end_ns: u64,
}

/// Bytes read per positional read when scanning record headers.
const SCAN_BLOCK: usize = 16 * 1024;

/// A small positional read cache for the header scan.
struct Block<'f> {
    file: &'f File,
    len: u64,
    off: u64,
    buf: Vec<u8>,
}

impl<'f> Block<'f> {
    fn new(file: &'f File, len: u64) -> Self {
        Block {
            file,
            len,
            off: 0,
            buf: Vec::new(),
        }
    }

    /// `n` bytes at `off`, or `None` when the file ends before.
    fn get(&mut self, off: u64, n: usize) -> std::io::Result<Option<&[u8]>> {
        let end = match off.checked_add(n as u64) {
            Some(e) if e <= self.len => e,
            _ => return Ok(None),
        };
        let have = off >= self.off && end <= self.off + self.buf.len() as u64;
        if !have {
            let want = (n.max(SCAN_BLOCK) as u64).min(self.len - off) as usize;
            self.buf.resize(want, 0);
            self.file.read_exact_at(&mut self.buf, off)?;
            self.off = off;
        }
        let s = (off - self.off) as usize;
        Ok(Some(&self.buf[s..s + n]))
    }
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

fn le_u32(b: &[u8]) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[..4]);
    u32::from_le_bytes(a)
}

impl Recording {
    /// Opens a recording: through its summary when it has one, else by one linear scan.
    pub fn open(path: impl AsRef<Path>) -> Result<Recording, ReadError> {
        let path = path.as_ref().to_path_buf();
        let io = |cause| ReadError::Io {
            path: path.display().to_string(),
            cause,
        };
        let file = File::open(&path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let mut magic = [0u8; 8];
        if file_len < 8 || file.read_exact_at(&mut magic, 0).is_err() || magic != MAGIC {
            return Err(ReadError::NotMcap(path.display().to_string()));
        }
        if let Err(why) = header_after_magic(&file, file_len) {
            return Err(ReadError::NotRecording {
                path: path.display().to_string(),
                why,
            });
        }
        let mut rec = Recording {
            path,
            file,
            file_len,
            chunks: Vec::new(),
            loose: Vec::new(),
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            channel_scan: 0,
            metadata: Vec::new(),
            source: IndexSource::Summary,
            torn: None,
            damage: Vec::new(),
            message_count: None,
            start_ns: 0,
            end_ns: 0,
        };
        let summary = rec.read_summary();
        match summary {
            Some(s)
                if !s.chunk_indexes.is_empty()
                    || s.stats.as_ref().is_some_and(|st| st.message_count == 0) =>
            {
                rec.load_summary(s)?
            }
            _ => rec.linear_scan()?,
        }
        Ok(rec)
    }

    fn damaged(&self, what: String) -> ReadError {
        ReadError::Damaged {
            path: self.path.display().to_string(),
            what,
        }
    }

    fn io_err(&self, cause: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.display().to_string(),
            cause,
        }
    }

    /// The summary, or `None` for a file without one (or with a damaged end).
    fn read_summary(&self) -> Option<mcap::Summary> {
        let mut r = SummaryReader::new_with_options(
            SummaryReaderOptions::default().with_file_size(self.file_len),
        );
        let mut pos = 0u64;
        while let Some(ev) = r.next_event() {
            match ev.ok()? {
                SummaryReadEvent::ReadRequest(n) => {
                    let avail = self.file_len.saturating_sub(pos).min(n as u64) as usize;
                    let buf = r.insert(avail);
                    self.file.read_exact_at(buf, pos).ok()?;
                    pos += avail as u64;
                    r.notify_read(avail);
                }
                SummaryReadEvent::SeekRequest(to) => {
                    pos = match to {
                        std::io::SeekFrom::Start(p) => p,
                        std::io::SeekFrom::End(d) => self.file_len.checked_add_signed(d)?,
                        std::io::SeekFrom::Current(d) => pos.checked_add_signed(d)?,
                    };
                    r.notify_seeked(pos);
                }
            }
        }
        r.finish()
    }

    fn load_summary(&mut self, s: mcap::Summary) -> Result<(), ReadError> {
        self.source = IndexSource::Summary;
        for (id, c) in &s.channels {
            self.channels.insert(
                *id,
                ChannelInfo {
                    id: *id,
                    topic: c.topic.clone(),
                    message_encoding: c.message_encoding.clone(),
                    schema_name: c.schema.as_ref().map(|s| s.name.clone()),
                    schema_encoding: c.schema.as_ref().map(|s| s.encoding.clone()),
                },
            );
        }
        for (id, sc) in &s.schemas {
            self.schemas
                .insert(*id, (sc.name.clone(), sc.encoding.clone()));
        }
        self.chunks = s
            .chunk_indexes
            .iter()
            .map(|c| ChunkInfo {
                offset: c.chunk_start_offset,
                length: c.chunk_length,
                start_ns: c.message_start_time,
                end_ns: c.message_end_time,
            })
            .collect();
        self.chunks.sort_by_key(|c| c.offset);
        // The summary lists every channel: nothing to discover in the chunks.
        self.channel_scan = self.chunks.len();
        for mi in &s.metadata_indexes {
            let m = self.read_metadata_at(mi.offset, mi.length)?;
            self.metadata.push(m);
        }
        match s.stats {
            Some(st) => {
                self.message_count = Some(st.message_count);
                self.start_ns = st.message_start_time;
                self.end_ns = st.message_end_time;
            }
            None => self.time_range_from_chunks(),
        }
        Ok(())
    }

    fn time_range_from_chunks(&mut self) {
        // A chunk without messages (only schema and channel records) says 0..0.
        let with = || self.chunks.iter().filter(|c| c.end_ns != 0);
        let starts = with().map(|c| c.start_ns);
        let ends = with().map(|c| c.end_ns);
        let ls = self.loose.iter().map(|m| m.log_time);
        self.start_ns = starts.chain(ls.clone()).min().unwrap_or(0);
        self.end_ns = ends.chain(ls).max().unwrap_or(self.start_ns);
    }

    fn read_metadata_at(&self, offset: u64, length: u64) -> Result<MetadataRecord, ReadError> {
        let buf = self.read_record(offset, length)?;
        match mcap::parse_record(op::METADATA, &buf[9..]) {
            Ok(Record::Metadata(m)) => Ok(MetadataRecord {
                name: m.name,
                values: m.metadata,
            }),
            _ => Err(self.damaged(format!("bad metadata record at offset {offset}"))),
        }
    }

    fn read_record(&self, offset: u64, length: u64) -> Result<Vec<u8>, ReadError> {
        let end = offset.checked_add(length);
        if length < 9 || end.is_none_or(|e| e > self.file_len) {
            return Err(self.damaged(format!(
                "index points outside the file (offset {offset}, length {length})"
            )));
        }
        let mut buf = vec![0u8; length as usize];
        self.file
            .read_exact_at(&mut buf, offset)
            .map_err(|e| self.io_err(e))?;
        Ok(buf)
    }

    /// Builds the chunk index from the record headers; stops at a torn end.
    fn linear_scan(&mut self) -> Result<(), ReadError> {
        self.source = IndexSource::LinearScan;
        let file = self.file.try_clone().map_err(|e| self.io_err(e))?;
        let mut blk = Block::new(&file, self.file_len);
        let mut off = MAGIC.len() as u64;
        // Messages counted from the chunks' message indexes; files written without them
        // (the recorder's) leave the count unknown.
        let mut count = 0u64;
        let mut counted = true;
        let mut indexes = 0u64;
        loop {
            if off == self.file_len {
                self.torn = Some(format!("the file ends at offset {off} without a footer"));
                break;
            }
            let Some(h) = blk.get(off, 9).map_err(|e| self.io_err(e))? else {
                self.torn = Some(format!("record header cut at offset {off} (file end)"));
                break;
            };
            let opcode = h[0];
            let len = le_u64(&h[1..9]);
            // No writer writes opcode 0: bytes overwritten (e.g. zeroed) in the middle.
            if opcode == 0 {
                let what = format!(
                    "invalid record (opcode 0x00) at offset {off}: the rest of the file cannot \
                     be read"
                );
                self.damage.push(Damage {
                    offset: off,
                    length: self.file_len - off,
                    span_ns: None,
                    what: what.clone(),
                });
                self.torn = Some(what);
                break;
            }
            let total = match len.checked_add(9) {
                Some(t) if off.checked_add(t).is_some_and(|e| e <= self.file_len) => t,
                _ => {
                    self.torn = Some(format!(
                        "record 0x{opcode:02x} at offset {off} is cut by the end of the file \
                         (the writer stopped while writing it)"
                    ));
                    break;
                }
            };
            match opcode {
                op::CHUNK => {
                    // start, end, uncompressed size, crc, compression (string), compressed size.
                    let Some(fixed) = blk.get(off + 9, 32).map_err(|e| self.io_err(e))? else {
                        self.torn = Some(format!("chunk at offset {off} is cut"));
                        break;
                    };
                    let start_ns = le_u64(&fixed[0..8]);
                    let end_ns = le_u64(&fixed[8..16]);
                    let clen = u64::from(le_u32(&fixed[28..32]));
                    let header = 32 + clen + 8;
                    let compressed = match blk
                        .get(off + 9 + 32 + clen, 8)
                        .map_err(|e| self.io_err(e))?
                    {
                        Some(b) if header <= len => le_u64(b),
                        _ => {
                            self.torn = Some(format!("chunk at offset {off} has a bad header"));
                            break;
                        }
                    };
                    if header.checked_add(compressed) != Some(len) {
                        self.torn = Some(format!(
                            "chunk at offset {off} is inconsistent (unfinished)"
                        ));
                        break;
                    }
                    self.chunks.push(ChunkInfo {
                        offset: off,
                        length: total,
                        start_ns,
                        end_ns,
                    });
                }
                // Channel id (2), then an array (u32 byte length) of 16-byte entries.
                op::MESSAGE_INDEX if len >= 6 => {
                    count += (len - 6) / 16;
                    indexes += 1;
                }
                op::METADATA | op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                    let body = match blk.get(off + 9, len as usize).map_err(|e| self.io_err(e))? {
                        Some(b) => b.to_vec(),
                        None => {
                            self.torn = Some(format!("record at offset {off} is cut"));
                            break;
                        }
                    };
                    match mcap::parse_record(opcode, &body) {
                        Ok(r) => {
                            if matches!(r, Record::Message { .. }) {
                                counted = false;
                            }
                            self.take_record(r)
                        }
                        Err(e) => {
                            self.torn = Some(format!("record at offset {off} does not parse: {e}"));
                            break;
                        }
                    }
                }
                op::FOOTER => break,
                _ => {}
            }
            off += total;
        }
        if indexes == 0 && !self.chunks.is_empty() {
            counted = false;
        }
        self.message_count = counted.then_some(count);
        self.time_range_from_chunks();
        Ok(())
    }

    /// Keeps what a record outside or inside a chunk tells.
    fn take_record(&mut self, r: Record<'_>) {
        match r {
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                let schema = self.schemas.get(&c.schema_id).cloned();
                self.channels.entry(c.id).or_insert(ChannelInfo {
                    id: c.id,
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    schema_name: schema.as_ref().map(|s| s.0.clone()),
                    schema_encoding: schema.map(|s| s.1),
                });
            }
            Record::Metadata(m) => self.metadata.push(MetadataRecord {
                name: m.name,
                values: m.metadata,
            }),
            Record::Message { header, data } => self.loose.push(Message {
                channel: header.channel_id,
                sequence: header.sequence,
                log_time: header.log_time,
                publish_time: header.publish_time,
                data: data.into_owned(),
            }),
            _ => {}
        }
    }

    /// Decompresses chunk `i` (file order): its messages, and the schema and channel records
    /// it holds are added to the recording.
    fn load_chunk(&mut self, i: usize) -> Result<Vec<Message>, ReadError> {
        let c = self.chunks[i];
        let buf = self.read_record(c.offset, c.length)?;
        let (header, data) = match mcap::parse_record(op::CHUNK, &buf[9..]) {
            Ok(Record::Chunk { header, data }) => (header, data),
            _ => return Err(self.damaged(format!("bad chunk at offset {}", c.offset))),
        };
        let reader = records_of(header, &data)
            .map_err(|e| self.damaged(format!("chunk at offset {}: {e}", c.offset)))?;
        let mut out = Vec::new();
        for r in reader {
            let r = r.map_err(|e| self.damaged(format!("chunk at offset {}: {e}", c.offset)))?;
            match r {
                Record::Message { header, data } => out.push(Message {
                    channel: header.channel_id,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                }),
                other => self.take_record(other),
            }
        }
        Ok(out)
    }

    /// [`Self::load_chunk`], keeping a damaged chunk in [`Self::damage`].
    fn load_chunk_noting(&mut self, i: usize) -> Result<Vec<Message>, ReadError> {
        let r = self.load_chunk(i);
        if let Err(ReadError::Damaged { what, .. }) = &r {
            let c = self.chunks[i];
            if !self.damage.iter().any(|d| d.offset == c.offset) {
                let rel = |t: u64| t.saturating_sub(self.start_ns);
                self.damage.push(Damage {
                    offset: c.offset,
                    length: c.length,
                    span_ns: Some((rel(c.start_ns), rel(c.end_ns))),
                    what: what.clone(),
                });
            }
        }
        r
    }

    /// Reads every chunk once and returns every damaged part of the file: what any full
    /// read skips. `Err` only when the file cannot be read at all (I/O).
    pub fn check(&mut self) -> Result<&[Damage], ReadError> {
        for i in 0..self.chunks.len() {
            match self.load_chunk_noting(i) {
                Ok(_) | Err(ReadError::Damaged { .. }) => {}
                Err(e) => return Err(e),
            }
        }
        self.channel_scan = self.chunks.len();
        Ok(&self.damage)
    }

    /// The damaged parts met so far (all of them after [`Self::check`]), in the order found.
    pub fn damage(&self) -> &[Damage] {
        &self.damage
    }

    /// Looks for channel `id` in the chunks not searched yet (file order, up to `before`).
    fn discover_channel(&mut self, id: u16, before: usize) {
        while !self.channels.contains_key(&id) && self.channel_scan < before.min(self.chunks.len())
        {
            let i = self.channel_scan;
            self.channel_scan += 1;
            // Only the channel and schema records matter here; a damaged chunk is noted.
            let _ = self.load_chunk_noting(i);
        }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How the index was obtained (summary, or a linear scan of an unfinished file).
    pub fn index_source(&self) -> &IndexSource {
        &self.source
    }

    /// True when the file has its summary (it was finished).
    pub fn indexed(&self) -> bool {
        self.source == IndexSource::Summary
    }

    /// For a file without a summary: where and why the readable part ends.
    pub fn torn(&self) -> Option<&str> {
        self.torn.as_deref()
    }

    /// Earliest log time, ns since the Unix epoch (0 for an empty recording).
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Latest log time, ns since the Unix epoch.
    pub fn end_ns(&self) -> u64 {
        self.end_ns
    }

    /// `end - start`, ns.
    pub fn duration_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.start_ns)
    }

    /// Number of messages, when the file says (summary statistics or message indexes).
    pub fn message_count(&self) -> Option<u64> {
        self.message_count
    }

    /// The chunk index, in file order.
    pub fn chunks(&self) -> &[ChunkInfo] {
        &self.chunks
    }

    /// Size of the file, bytes.
    pub fn file_len(&self) -> u64 {
        self.file_len
    }

    /// The channels known so far. For a finished file that is every channel; for an
    /// unfinished one, see [`Self::all_channels`].
    pub fn known_channels(&self) -> impl Iterator<Item = &ChannelInfo> {
        self.channels.values()
    }

    /// Every channel: for an unfinished file this reads the chunks not searched yet.
    pub fn all_channels(&mut self) -> Vec<ChannelInfo> {
        let n = self.chunks.len();
        while self.channel_scan < n {
            let i = self.channel_scan;
            self.channel_scan += 1;
            let _ = self.load_chunk_noting(i);
        }
        self.channels.values().cloned().collect()
    }

    /// A channel by id.
    pub fn channel(&self, id: u16) -> Option<&ChannelInfo> {
        self.channels.get(&id)
    }

    /// The topic of a channel (`""` when unknown).
    pub fn topic(&self, id: u16) -> &str {
        self.channels
            .get(&id)
            .map(|c| c.topic.as_str())
            .unwrap_or("")
    }

    /// Every metadata record, in file order.
    pub fn metadata(&self) -> &[MetadataRecord] {
        &self.metadata
    }

    /// The last metadata record called `name`.
    pub fn metadata_named(&self, name: &str) -> Option<&MetadataRecord> {
        self.metadata.iter().rev().find(|m| m.name == name)
    }

    /// Messages with log time ≥ `from_ns`, in log-time order (ties in file order).
    pub fn messages_from(&mut self, from_ns: u64) -> Messages<'_> {
        let cursor = Cursor::new(self, from_ns);
        Messages { rec: self, cursor }
    }

    /// A detached cursor at `from_ns` (for owners that keep the recording and the cursor
    /// side by side, like the replay driver).
    pub fn cursor(&self, from_ns: u64) -> Cursor {
        Cursor::new(self, from_ns)
    }
}

/// `Ok` when a complete, parseable header record follows the magic (the first record of
/// every MCAP file); else what is wrong.
fn header_after_magic(file: &File, file_len: u64) -> Result<(), String> {
    let at = MAGIC.len() as u64;
    let mut h = [0u8; 9];
    if file_len < at + 9 || file.read_exact_at(&mut h, at).is_err() {
        return Err(format!(
            "the file ends ({file_len} bytes) before its header record"
        ));
    }
    if h[0] != op::HEADER {
        return Err(format!(
            "the first record (offset {at}) is 0x{:02x}, not a header",
            h[0]
        ));
    }
    let len = le_u64(&h[1..9]);
    let body_at = at + 9;
    // A header is two short strings: anything longer than the file is cut or damaged.
    if len > file_len.saturating_sub(body_at) {
        return Err(format!(
            "the header record ({len} bytes) is cut by the end of the file ({file_len} bytes)"
        ));
    }
    let mut body = vec![0u8; len as usize];
    file.read_exact_at(&mut body, body_at)
        .map_err(|e| format!("cannot read the header record: {e}"))?;
    match mcap::parse_record(op::HEADER, &body) {
        Ok(Record::Header(_)) => Ok(()),
        _ => Err(format!("the header record at offset {at} does not parse")),
    }
}

fn records_of<'a>(
    header: records::ChunkHeader,
    data: &'a [u8],
) -> mcap::McapResult<mcap::read::ChunkReader<'a>> {
    mcap::read::ChunkReader::new(header, data)
}

#[derive(Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Key {
    log_time: u64,
    order: u64,
}

#[derive(Debug)]
struct Pending {
    key: Key,
    msg: Message,
}

impl PartialEq for Pending {
    fn eq(&self, o: &Self) -> bool {
        self.key == o.key
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.key.cmp(&o.key)
    }
}

/// A read position in a recording: a merge of the chunks overlapping it, so messages come
/// out in log-time order even when chunks overlap in time.
#[derive(Debug)]
pub struct Cursor {
    from_ns: u64,
    /// Chunk numbers (file order) sorted by start time, still to load.
    order: Vec<usize>,
    next: usize,
    heap: BinaryHeap<Reverse<Pending>>,
    serial: u64,
    loose_loaded: bool,
    filter: Option<HashSet<u16>>,
}

impl Cursor {
    fn new(rec: &Recording, from_ns: u64) -> Cursor {
        let mut order: Vec<usize> = (0..rec.chunks.len())
            .filter(|&i| rec.chunks[i].end_ns >= from_ns)
            .collect();
        order.sort_by_key(|&i| (rec.chunks[i].start_ns, i));
        Cursor {
            from_ns,
            order,
            next: 0,
            heap: BinaryHeap::new(),
            serial: 0,
            loose_loaded: false,
            filter: None,
        }
    }

    /// Only messages of these channels.
    pub fn only(mut self, channels: impl IntoIterator<Item = u16>) -> Cursor {
        self.filter = Some(channels.into_iter().collect());
        self
    }

    fn push(&mut self, m: Message) {
        if m.log_time < self.from_ns
            || self
                .filter
                .as_ref()
                .is_some_and(|f| !f.contains(&m.channel))
        {
            return;
        }
        self.serial += 1;
        self.heap.push(Reverse(Pending {
            key: Key {
                log_time: m.log_time,
                order: self.serial,
            },
            msg: m,
        }));
    }

    /// The next message (log-time order), `None` at the end of the readable part.
    pub fn next(&mut self, rec: &mut Recording) -> Option<Result<Message, ReadError>> {
        if !self.loose_loaded {
            self.loose_loaded = true;
            for m in rec.loose.clone() {
                self.push(m);
            }
        }
        loop {
            let head = self.heap.peek().map(|p| p.0.key.log_time);
            let Some(&ci) = self.order.get(self.next) else {
                break;
            };
            let start = rec.chunks[ci].start_ns;
            if head.is_some_and(|h| h < start) {
                break;
            }
            self.next += 1;
            match rec.load_chunk_noting(ci) {
                Ok(msgs) => {
                    let unknown: HashSet<u16> = msgs
                        .iter()
                        .map(|m| m.channel)
                        .filter(|c| !rec.channels.contains_key(c))
                        .collect();
                    for c in unknown {
                        rec.discover_channel(c, ci);
                    }
                    for m in msgs {
                        self.push(m);
                    }
                }
                Err(e) => return Some(Err(e)),
            }
        }
        self.heap.pop().map(|p| Ok(p.0.msg))
    }

    /// Log time of the next message without taking it.
    pub fn peek_time(&mut self, rec: &mut Recording) -> Option<u64> {
        match self.next(rec)? {
            Ok(m) => {
                let t = m.log_time;
                // Put it back at the front (its key is the smallest).
                self.heap.push(Reverse(Pending {
                    key: Key {
                        log_time: t,
                        order: 0,
                    },
                    msg: m,
                }));
                Some(t)
            }
            Err(_) => None,
        }
    }
}

/// An iterator over a recording's messages in log-time order (see
/// [`Recording::messages_from`]).
pub struct Messages<'a> {
    rec: &'a mut Recording,
    cursor: Cursor,
}

impl Messages<'_> {
    /// Only messages of these channels.
    pub fn only(mut self, channels: impl IntoIterator<Item = u16>) -> Self {
        self.cursor.filter = Some(channels.into_iter().collect());
        self
    }

    /// The recording (e.g. to resolve a channel's topic).
    pub fn recording(&self) -> &Recording {
        self.rec
    }
}

impl Iterator for Messages<'_> {
    type Item = Result<Message, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.cursor.next(self.rec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// Writes a test recording: `secs` seconds of 3 channels (two at 10 Hz, one at 1 Hz), a
    /// chunk flushed every second, a `roster` metadata record. Returns the writer unfinished
    /// when `finish` is false (as if the writer was killed: `mem::forget`).
    fn write(path: &Path, secs: u64, finish: bool, t0: u64) -> u64 {
        let f = File::create(path).unwrap();
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .create(f)
            .unwrap();
        let s = w
            .add_schema("mochi.Telemetry", "jsonschema", b"{}")
            .unwrap();
        let none = BTreeMap::new();
        let a = w
            .add_channel(s, "/blimp/a/telemetry", "json", &none)
            .unwrap();
        let b = w
            .add_channel(s, "/blimp/b/telemetry", "json", &none)
            .unwrap();
        let mut meta = BTreeMap::new();
        meta.insert("members".to_string(), "a,b".to_string());
        w.write_metadata(&mcap::records::Metadata {
            name: "roster".into(),
            metadata: meta,
        })
        .unwrap();
        let mut hb = None;
        let mut n = 0u64;
        for k in 0..secs * 10 {
            let t = t0 + k * 100_000_000;
            for (ch, off) in [(a, 0u64), (b, 30_000_000)] {
                let data = format!("{{\"k\":{k},\"t\":{}}}", t + off);
                w.write_to_known_channel(
                    &records::MessageHeader {
                        channel_id: ch,
                        sequence: k as u32,
                        log_time: t + off,
                        publish_time: t + off,
                    },
                    data.as_bytes(),
                )
                .unwrap();
                n += 1;
            }
            if k % 10 == 5 {
                // A channel that first appears late (a blimp heard later).
                let c = match hb {
                    Some(c) => c,
                    None => {
                        let c = w.add_channel(0, "/mochi/link", "json", &none).unwrap();
                        hb = Some(c);
                        c
                    }
                };
                w.write_to_known_channel(
                    &records::MessageHeader {
                        channel_id: c,
                        sequence: k as u32,
                        log_time: t + 50_000_000,
                        publish_time: t,
                    },
                    b"{}",
                )
                .unwrap();
                n += 1;
            }
            if k % 10 == 9 {
                w.flush().unwrap();
            }
        }
        if finish {
            w.finish().unwrap();
        } else {
            std::mem::forget(w);
        }
        n
    }

    const T0: u64 = 1_700_000_000_000_000_000;

    fn all(rec: &mut Recording, from: u64) -> Vec<Message> {
        rec.messages_from(from).map(|m| m.unwrap()).collect()
    }

    #[test]
    fn finished_file_opens_through_its_summary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.mcap");
        let n = write(&p, 5, true, T0);
        let mut rec = Recording::open(&p).unwrap();
        assert!(rec.indexed());
        assert_eq!(rec.torn(), None);
        assert_eq!(rec.message_count(), Some(n));
        assert_eq!(rec.start_ns(), T0);
        assert_eq!(rec.end_ns(), T0 + 49 * 100_000_000 + 30_000_000);
        let topics: Vec<_> = rec.known_channels().map(|c| c.topic.clone()).collect();
        assert_eq!(
            topics,
            ["/blimp/a/telemetry", "/blimp/b/telemetry", "/mochi/link"]
        );
        let a = rec
            .known_channels()
            .find(|c| c.topic == "/blimp/a/telemetry")
            .unwrap();
        assert_eq!(a.schema_name.as_deref(), Some("mochi.Telemetry"));
        assert_eq!(a.message_encoding, "json");
        let link = rec
            .known_channels()
            .find(|c| c.topic == "/mochi/link")
            .unwrap();
        assert_eq!(link.schema_name, None);
        assert_eq!(
            rec.metadata_named("roster").unwrap().values["members"],
            "a,b"
        );
        let msgs = all(&mut rec, 0);
        assert_eq!(msgs.len() as u64, n);
        assert!(msgs.windows(2).all(|w| w[0].log_time <= w[1].log_time));
    }

    #[test]
    fn seek_starts_at_the_first_message_at_or_after_t() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.mcap");
        write(&p, 6, true, T0);
        let mut rec = Recording::open(&p).unwrap();
        for target in [
            0,
            T0 + 2_345_000_000,
            T0 + 3_030_000_000,
            T0 + 3_030_000_001,
        ] {
            let first = rec.messages_from(target).next().unwrap().unwrap();
            assert!(first.log_time >= target);
            // Nothing in the file lies between the target and the first message.
            let before: Vec<_> = all(&mut rec, 0)
                .into_iter()
                .filter(|m| m.log_time >= target && m.log_time < first.log_time)
                .collect();
            assert!(before.is_empty(), "{target}: skipped {before:?}");
        }
        assert!(rec.messages_from(T0 + 10_000_000_000).next().is_none());
    }

    #[test]
    fn killed_writer_is_read_by_a_linear_scan_up_to_the_last_flush() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("killed.mcap");
        // 4.5 s: four flushed chunks, then half a second in the chunk being written.
        let f = File::create(&p).unwrap();
        drop(f);
        write(&p, 4, false, T0);
        {
            // Append the placeholder of a chunk being written, as the writer leaves it.
            use std::io::Write;
            let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
            f.write_all(&[op::CHUNK]).unwrap();
            f.write_all(&u64::MAX.to_le_bytes()).unwrap();
            f.write_all(&[0xff; 20]).unwrap();
        }
        let mut rec = Recording::open(&p).unwrap();
        assert!(!rec.indexed());
        let why = rec.torn().unwrap();
        assert!(why.contains("cut by the end of the file"), "{why}");
        assert_eq!(
            rec.chunks().len(),
            4 + 1,
            "the metadata closes the first chunk"
        );
        assert_eq!(
            rec.metadata_named("roster").unwrap().values["members"],
            "a,b"
        );
        let msgs = all(&mut rec, 0);
        // 40 samples on 2 channels + 4 link messages, every one up to the last flush.
        assert_eq!(msgs.len(), 84);
        assert_eq!(rec.message_count(), Some(84));
        assert_eq!(rec.end_ns(), T0 + 39 * 100_000_000 + 30_000_000);
        assert!(rec.known_channels().any(|c| c.topic == "/mochi/link"));
    }

    #[test]
    fn a_torn_recording_of_the_recorder_reads_whole_with_its_count_unknown() {
        // The recorder writes no message indexes: a file it never finished has no count to
        // give, and every message up to its last flush still reads.
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("torn.mcap");
        let opts = crate::writer::WriterOptions::default();
        let mut w = crate::writer::Writer::new(File::create(&p).unwrap(), opts).unwrap();
        let c = w.json_channel("/x", "x", "{}").unwrap();
        for i in 0..30u64 {
            let t = T0 + i * 100_000_000;
            w.write_json(c, t, None, &serde_json::json!({ "i": i }))
                .unwrap();
            w.tick(t).unwrap();
        }
        w.flush().unwrap();
        w.abandon();
        let mut rec = Recording::open(&p).unwrap();
        assert!(!rec.indexed());
        assert_eq!(rec.message_count(), None);
        assert_eq!(all(&mut rec, 0).len(), 30);
    }

    #[test]
    fn truncated_file_keeps_every_complete_chunk_and_seeks_with_channels_found_lazily() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("full.mcap");
        write(&p, 8, true, T0);
        let full = Recording::open(&p).unwrap();
        let chunks = full.chunks().to_vec();
        // Cut in the middle of the 6th chunk.
        let cut = chunks[5].offset + chunks[5].length / 2;
        let bytes = std::fs::read(&p).unwrap();
        let q = d.path().join("cut.mcap");
        std::fs::write(&q, &bytes[..cut as usize]).unwrap();
        let mut rec = Recording::open(&q).unwrap();
        assert!(!rec.indexed());
        assert!(rec.torn().is_some());
        assert_eq!(rec.chunks(), &chunks[..5]);
        // Seek into the 4th chunk: its messages' channels are defined in the first chunk,
        // which the cursor finds on demand.
        let target = chunks[3].start_ns + 200_000_000;
        let m = rec.messages_from(target).next().unwrap().unwrap();
        assert!(m.log_time >= target && m.log_time < target + 100_000_000);
        assert!(rec.topic(m.channel).starts_with("/blimp/"));
        let topics: Vec<_> = rec.all_channels().into_iter().map(|c| c.topic).collect();
        assert_eq!(topics.len(), 3);
    }

    #[test]
    fn the_recorders_writer_abandoned_mid_chunk_reads_up_to_its_last_flush() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("rec.mcap");
        let f = File::create(&p).unwrap();
        let mut w = crate::Writer::new(f, crate::WriterOptions::default()).unwrap();
        let c = w
            .json_channel("/blimp/x/telemetry", "mochi.Telemetry", "{}")
            .unwrap();
        // 3.5 s at 10 Hz: the writer flushes every second of log time.
        for k in 0..35u64 {
            w.write_json(
                c,
                T0 + k * 100_000_000,
                None,
                &serde_json::json!({ "k": k }),
            )
            .unwrap();
        }
        let flushed = w.bytes();
        w.abandon();
        assert!(std::fs::metadata(&p).unwrap().len() >= flushed);
        let mut rec = Recording::open(&p).unwrap();
        assert!(!rec.indexed());
        assert!(rec.torn().is_some());
        let msgs = all(&mut rec, 0);
        assert!((30..35).contains(&msgs.len()), "{} messages", msgs.len());
        for (k, m) in msgs.iter().enumerate() {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(v["k"], k as u64);
        }
        assert_eq!(rec.topic(msgs[0].channel), "/blimp/x/telemetry");
    }

    #[test]
    fn filter_keeps_only_the_channels_asked() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.mcap");
        write(&p, 3, true, T0);
        let mut rec = Recording::open(&p).unwrap();
        let b = rec
            .known_channels()
            .find(|c| c.topic == "/blimp/b/telemetry")
            .unwrap()
            .id;
        let msgs: Vec<_> = rec.messages_from(0).only([b]).map(|m| m.unwrap()).collect();
        assert_eq!(msgs.len(), 30);
        assert!(msgs.iter().all(|m| m.channel == b));
    }

    #[test]
    fn cursor_peek_does_not_lose_a_message() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.mcap");
        let n = write(&p, 2, true, T0);
        let mut rec = Recording::open(&p).unwrap();
        let mut c = rec.cursor(0);
        let mut got = 0;
        let mut last = 0;
        while let Some(t) = c.peek_time(&mut rec) {
            let m = c.next(&mut rec).unwrap().unwrap();
            assert_eq!(m.log_time, t);
            assert!(t >= last);
            last = t;
            got += 1;
        }
        assert_eq!(got, n);
    }

    #[test]
    fn not_an_mcap_file_and_missing_file_are_typed_errors() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.mcap");
        std::fs::write(&p, b"hello, not mcap").unwrap();
        let e = Recording::open(&p).unwrap_err();
        assert!(matches!(e, ReadError::NotMcap(_)), "{e}");
        assert!(e.to_string().contains("not an MCAP file"));
        let e = Recording::open(d.path().join("missing.mcap")).unwrap_err();
        assert!(matches!(e, ReadError::Io { .. }), "{e}");
        assert!(e.to_string().contains("missing.mcap"));
    }

    #[test]
    fn a_file_with_the_magic_but_no_header_record_is_not_a_recording() {
        let d = tempfile::tempdir().unwrap();
        let full = d.path().join("full.mcap");
        write(&full, 2, true, T0);
        let bytes = std::fs::read(&full).unwrap();
        let p = d.path().join("x.mcap");
        // The first 16 bytes of a recording, the magic alone, the magic twice, the magic
        // and zeros: each used to open as a 0 s recording.
        let mut zeros = MAGIC.to_vec();
        zeros.extend([0u8; 64]);
        for (what, b) in [
            ("16 bytes", bytes[..16].to_vec()),
            ("the magic", MAGIC.to_vec()),
            ("two magics", [MAGIC, MAGIC].concat()),
            ("zeros", zeros),
        ] {
            std::fs::write(&p, &b).unwrap();
            let e = Recording::open(&p).unwrap_err();
            assert!(matches!(e, ReadError::NotRecording { .. }), "{what}: {e}");
            assert!(e.to_string().contains("not an MCAP recording"), "{e}");
        }
        // Positive control: the file cut just after its header is a recording (unfinished,
        // empty), and so is the whole file.
        let header_end = 8 + 9 + le_u64(&bytes[9..17]) as usize;
        std::fs::write(&p, &bytes[..header_end]).unwrap();
        let rec = Recording::open(&p).unwrap();
        assert!(!rec.indexed());
        assert_eq!(rec.duration_ns(), 0);
        assert!(Recording::open(&full).unwrap().indexed());
    }

    /// `path` with `n` zero bytes written at `at`.
    fn zero(path: &Path, at: u64, n: usize) {
        let f = std::fs::OpenOptions::new().write(true).open(path).unwrap();
        f.write_all_at(&vec![0u8; n], at).unwrap();
    }

    #[test]
    fn zeroed_bytes_in_a_chunk_are_skipped_and_reported_where() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.mcap");
        let n = write(&p, 5, true, T0);
        let chunks = Recording::open(&p).unwrap().chunks().to_vec();
        let hit = chunks[2];
        zero(&p, hit.offset + hit.length / 2, 64);
        let mut rec = Recording::open(&p).unwrap();
        // Reading everything skips the damaged chunk, says so, and keeps the rest.
        let mut ok = 0u64;
        let mut errors = 0;
        for m in rec.messages_from(0) {
            match m {
                Ok(_) => ok += 1,
                Err(ReadError::Damaged { .. }) => errors += 1,
                Err(e) => panic!("{e}"),
            }
        }
        assert_eq!(errors, 1);
        assert!(ok > 0 && ok < n, "{ok} of {n}");
        let found = rec.damage().to_vec();
        assert_eq!(found.len(), 1);
        assert_eq!((found[0].offset, found[0].length), (hit.offset, hit.length));
        let (a, b) = found[0].span_ns.unwrap();
        assert_eq!((a, b), (hit.start_ns - T0, hit.end_ns - T0));
        assert!(
            found[0]
                .to_string()
                .starts_with(&format!("offset {}", hit.offset))
        );
        // A check finds the same part up front.
        let mut fresh = Recording::open(&p).unwrap();
        assert_eq!(fresh.check().unwrap(), &found[..]);
        // Positive control: an intact file has no damage.
        let q = d.path().join("b.mcap");
        write(&q, 5, true, T0);
        let mut intact = Recording::open(&q).unwrap();
        assert!(intact.check().unwrap().is_empty());
        assert_eq!(all(&mut intact, 0).len() as u64, n);
    }

    #[test]
    fn zeroed_bytes_in_an_unfinished_file_are_damage_not_its_end() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.mcap");
        write(&p, 5, true, T0);
        let chunks = Recording::open(&p).unwrap().chunks().to_vec();
        let bytes = std::fs::read(&p).unwrap();
        // Unfinished (cut in the last chunk), with the start of the 3rd chunk zeroed.
        let last = chunks[chunks.len() - 1];
        let q = d.path().join("cut.mcap");
        std::fs::write(&q, &bytes[..(last.offset + last.length / 2) as usize]).unwrap();
        zero(&q, chunks[2].offset, 32);
        let rec = Recording::open(&q).unwrap();
        assert!(!rec.indexed());
        assert_eq!(rec.chunks().len(), 2, "read up to the damage");
        let dmg = rec.damage();
        assert_eq!(dmg.len(), 1);
        assert_eq!(dmg[0].offset, chunks[2].offset);
        assert!(dmg[0].what.contains("opcode 0x00"), "{}", dmg[0]);
        // Positive control: the same cut without zeros is an ordinary torn end.
        std::fs::write(&q, &bytes[..(last.offset + last.length / 2) as usize]).unwrap();
        let rec = Recording::open(&q).unwrap();
        assert!(rec.damage().is_empty());
        assert!(rec.torn().is_some());
        assert_eq!(rec.chunks().len(), chunks.len() - 1);
    }
}
