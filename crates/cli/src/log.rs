//! MCAP logs of closed-loop runs, readable in Foxglove and from Python.
//!
//! Each numeric topic carries one ROS 2 message of named `float64` fields a tick,
//! CDR-encoded (message encoding `cdr`) under its `ros2msg` definition (one line
//! `float64 q2_rad  # rad` a field): the encoding ROS 2 itself records in MCAP, which
//! Foxglove plots directly and Python decodes with `mcap-ros2-support`. It costs
//! 8 bytes a value, where JSON's shortest round-trip text cost about 30 with its key
//! (the 300 s King Louie log: 87 MB of JSON before compression). The 3D frames are
//! `foxglove_msgs/msg/FrameTransforms` in CDR as well; the rare messages (the 3D
//! scene, the event log) are JSON under a JSON Schema. Log time is the run's simulated
//! time in nanoseconds. [`read_log`] and [`read_topic`] read a log back, for review and
//! tests.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Why writing or reading a log failed.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be created, opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The MCAP layer refused a record or the file is not valid MCAP.
    #[error("{path}: MCAP: {}", chain(source))]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: mcap::McapError,
    },
    /// A message was not the message of numbers this module writes.
    #[error("{path}: topic {topic}: message {index} is not a message of numbers")]
    Message {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Index of the message within the topic.
        index: usize,
    },
    /// A message's field list does not match its channel's.
    #[error("topic {topic}: {got} values for {expected} fields")]
    FieldCount {
        /// The topic.
        topic: String,
        /// Fields of the channel.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

/// A log time: simulated seconds as nanoseconds (negative times as 0).
pub fn log_time_ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// An error with its causes: `I/O error from writing: No space left on device`.
fn chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        cause = c.source();
    }
    out
}

/// A channel of a [`McapLog`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Channel(usize);

struct ChannelInfo {
    id: u16,
    topic: String,
    /// The `float64` fields of a numeric channel (empty for the others).
    fields: Vec<String>,
    sequence: u32,
}

/// The CDR encapsulation header of a little-endian message (ROS 2's `CDR_LE`), the
/// first four bytes of every CDR message a log holds.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A channel's schema as MCAP records it: name, encoding (`ros2msg`, `jsonschema`) and
/// its bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Schema<'a> {
    /// The type's name, e.g. `softctl_msgs/msg/GrubState`.
    pub name: &'a str,
    /// How `data` describes it.
    pub encoding: &'a str,
    /// The definition.
    pub data: &'a [u8],
}

/// The ROS 2 type of a numeric schema: `softctl.GrubState` → `softctl_msgs/msg/GrubState`.
pub fn ros2_type(schema_name: &str) -> String {
    let (package, name) = schema_name
        .rsplit_once('.')
        .unwrap_or(("softctl", schema_name));
    format!("{package}_msgs/msg/{name}")
}

/// The `ros2msg` definition of a message of `float64` fields, each with its
/// description as a comment.
fn float64_definition(fields: &[(&str, &str)]) -> String {
    fields
        .iter()
        .map(|(name, description)| format!("float64 {name}  # {description}\n"))
        .collect()
}

/// The fields of a `ros2msg` definition made only of `float64` fields (comments and
/// blank lines aside), `None` for any other definition.
fn float64_fields(definition: &[u8]) -> Option<Vec<String>> {
    let text = std::str::from_utf8(definition).ok()?;
    let mut out = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut words = line.split_whitespace();
        match (words.next(), words.next(), words.next()) {
            (Some("float64"), Some(name), None) => out.push(name.to_string()),
            _ => return None,
        }
    }
    Some(out)
}

/// The `n` values of a CDR message of `n` `float64` fields, `None` if `data` is not one.
fn float64_values(data: &[u8], n: usize) -> Option<impl Iterator<Item = f64> + '_> {
    let body = data.strip_prefix(&CDR_LE[..2])?.get(2..)?;
    (body.len() == 8 * n).then(|| {
        body.chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
    })
}

/// The MCAP writer ([`crate::mcap_writer`]) on the buffered file.
type Writer = crate::mcap_writer::Writer<BufWriter<File>>;

/// An MCAP file being written.
///
/// The file is written under a temporary name beside its final one
/// (`run.mcap.part`) and renamed by [`McapLog::finish`], so that a run that fails or is
/// stopped never replaces a complete log with a broken one; what a killed run wrote
/// stays readable in the `.part` file up to its last closed chunk. A path that exists
/// and is not a regular file (`/dev/null`, a pipe) is written directly.
pub struct McapLog {
    path: PathBuf,
    temp: Option<PathBuf>,
    writer: Option<Writer>,
    failed: bool,
    channels: Vec<ChannelInfo>,
    buffer: Vec<u8>,
    tap: Option<Box<dyn Tap>>,
}

/// A second destination for every channel and message a log writes (the live view,
/// `crate::live`), in the log's order and with the log's bytes.
pub trait Tap: Send {
    /// A channel was added (index in order, from 0): topic, message encoding (`cdr`,
    /// `json`) and schema.
    fn channel(&mut self, topic: &str, message_encoding: &str, schema: Schema<'_>);
    /// A message on channel `channel` at simulated time `t` (s).
    fn message(&mut self, channel: usize, t: f64, data: &[u8]);
    /// The run is about to write simulated time `t`: wait if the tap paces the run.
    fn pace(&mut self, t: f64) {
        let _ = t;
    }
}

impl Drop for McapLog {
    /// A log dropped unfinished (a run that failed) is still closed with its summary,
    /// under its temporary name, unless a write had failed.
    fn drop(&mut self) {
        if let Some(mut w) = self.writer.take() {
            if !self.failed {
                let _ = w.finish();
            }
        }
    }
}

impl McapLog {
    /// Creates the file at `path` (under a temporary name until [`McapLog::finish`]),
    /// creating its parent folders. An existing file at `path` is replaced only by a
    /// finished log.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        let io = |source| LogError::Io {
            path: path.clone(),
            source,
        };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let special = std::fs::metadata(&path).is_ok_and(|m| !m.is_file());
        let temp = (!special).then(|| {
            let mut name = path.file_name().unwrap_or_default().to_os_string();
            name.push(".part");
            path.with_file_name(name)
        });
        let file = File::create(temp.as_ref().unwrap_or(&path)).map_err(io)?;
        let library = format!("softctl {}", env!("CARGO_PKG_VERSION"));
        let writer = Writer::new(BufWriter::new(file), "", &library).map_err(io)?;
        Ok(McapLog {
            path,
            temp,
            writer: Some(writer),
            failed: false,
            channels: Vec::new(),
            buffer: Vec::new(),
            tap: None,
        })
    }

    /// Sends every channel added and message written from now on to `tap` as well.
    pub fn set_tap(&mut self, tap: Box<dyn Tap>) {
        self.tap = Some(tap);
    }

    /// Lets the tap, if any, pace the run before simulated time `t` is written.
    pub fn pace(&mut self, t: f64) {
        if let Some(tap) = self.tap.as_mut() {
            tap.pace(t);
        }
    }

    /// The writer, unless a write failed before.
    fn writer(&mut self) -> Result<&mut Writer, LogError> {
        match (self.failed, self.writer.as_mut()) {
            (false, Some(w)) => Ok(w),
            _ => Err(LogError::Io {
                path: self.path.clone(),
                source: std::io::Error::other("an earlier write to this log failed"),
            }),
        }
    }

    /// Marks the log failed on an error, so it is never written or finished again.
    fn check<T>(&mut self, r: std::io::Result<T>) -> Result<T, LogError> {
        r.map_err(|source| {
            self.failed = true;
            LogError::Io {
                path: self.path.clone(),
                source,
            }
        })
    }

    /// Adds a topic whose messages hold the numbers `fields` (each documented by the
    /// matching entry of `descriptions`, e.g. its unit), under the ROS 2 type of
    /// `schema_name` ([`ros2_type`]): a `float64` field each, in CDR.
    pub fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        fields: &[(&str, &str)],
    ) -> Result<Channel, LogError> {
        let names = fields.iter().map(|(n, _)| (*n).to_string()).collect();
        let (name, definition) = (ros2_type(schema_name), float64_definition(fields));
        let schema = Schema {
            name: &name,
            encoding: "ros2msg",
            data: definition.as_bytes(),
        };
        self.add_channel(topic, "cdr", schema, names)
    }

    /// Adds a topic of CDR messages of the ROS 2 type `type_name` defined by
    /// `definition` (`ros2msg`, its dependencies after it, as ROS 2 writes them; e.g.
    /// `foxglove_msgs/msg/FrameTransforms`), written by [`McapLog::write_cdr`].
    pub fn cdr_channel(
        &mut self,
        topic: &str,
        type_name: &str,
        definition: &str,
    ) -> Result<Channel, LogError> {
        let schema = Schema {
            name: type_name,
            encoding: "ros2msg",
            data: definition.as_bytes(),
        };
        self.add_channel(topic, "cdr", schema, Vec::new())
    }

    /// Adds a topic of arbitrary JSON messages under the JSON Schema `schema` (e.g. one
    /// of Foxglove's, `foxglove.SceneUpdate`).
    pub fn json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &serde_json::Value,
    ) -> Result<Channel, LogError> {
        let text = schema.to_string();
        let schema = Schema {
            name: schema_name,
            encoding: "jsonschema",
            data: text.as_bytes(),
        };
        self.add_channel(topic, "json", schema, Vec::new())
    }

    /// Registers `schema` and a channel on `topic` of messages in `message_encoding`,
    /// holding `fields` (empty for any but a numeric channel).
    fn add_channel(
        &mut self,
        topic: &str,
        message_encoding: &str,
        schema: Schema<'_>,
        fields: Vec<String>,
    ) -> Result<Channel, LogError> {
        let r = self
            .writer()?
            .add_schema(schema.name, schema.encoding, schema.data);
        let schema_id = self.check(r)?;
        if let Some(tap) = self.tap.as_mut() {
            tap.channel(topic, message_encoding, schema);
        }
        let r = self
            .writer()?
            .add_channel(schema_id, topic, message_encoding);
        let id = self.check(r)?;
        self.channels.push(ChannelInfo {
            id,
            topic: topic.to_string(),
            fields,
            sequence: 0,
        });
        Ok(Channel(self.channels.len() - 1))
    }

    /// Writes `data` on `channel` at simulated time `t` (s).
    fn write_message(&mut self, channel: Channel, t: f64, data: &[u8]) -> Result<(), LogError> {
        let info = &mut self.channels[channel.0];
        let (id, sequence) = (info.id, info.sequence);
        info.sequence = info.sequence.wrapping_add(1);
        if let Some(tap) = self.tap.as_mut() {
            tap.message(channel.0, t, data);
        }
        let r = self
            .writer()?
            .write_message(id, sequence, log_time_ns(t), data);
        self.check(r)
    }

    /// Writes the JSON text `json` on a [`McapLog::json_channel`] at time `t` (s).
    pub fn write_json(&mut self, channel: Channel, t: f64, json: &str) -> Result<(), LogError> {
        self.write_message(channel, t, json.as_bytes())
    }

    /// Writes the CDR message `data` (its encapsulation header first) on a
    /// [`McapLog::cdr_channel`] at time `t` (s).
    pub fn write_cdr(&mut self, channel: Channel, t: f64, data: &[u8]) -> Result<(), LogError> {
        self.write_message(channel, t, data)
    }

    /// Writes one message at simulated time `t` (s): `values` in the channel's field
    /// order, as they are (a CDR `float64` holds NaN: a value not available).
    pub fn write(&mut self, channel: Channel, t: f64, values: &[f64]) -> Result<(), LogError> {
        let info = &mut self.channels[channel.0];
        if values.len() != info.fields.len() {
            return Err(LogError::FieldCount {
                topic: info.topic.clone(),
                expected: info.fields.len(),
                got: values.len(),
            });
        }
        let mut buffer = std::mem::take(&mut self.buffer);
        buffer.clear();
        buffer.extend_from_slice(&CDR_LE);
        for v in values {
            buffer.extend_from_slice(&v.to_le_bytes());
        }
        let r = self.write_message(channel, t, &buffer);
        self.buffer = buffer;
        r
    }

    /// Writes a metadata record `name` with `entries` (written where it is called:
    /// before the first message, so that a log cut short keeps it).
    pub fn metadata(
        &mut self,
        name: &str,
        entries: &BTreeMap<String, String>,
    ) -> Result<(), LogError> {
        let r = self.writer()?.write_metadata(name, entries);
        self.check(r)
    }

    /// Attaches a file `name` of `media_type` (e.g. the scenario, the robot's URDF).
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<(), LogError> {
        let r = self.writer()?.attach(name, media_type, data);
        self.check(r)
    }

    /// Closes the current chunk and writes it out, so that the file up to here survives
    /// the process being killed.
    pub fn flush(&mut self) -> Result<(), LogError> {
        let r = self.writer()?.flush();
        self.check(r)
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<PathBuf, LogError> {
        let r = self.writer()?.finish();
        self.check(r)?;
        // Flush the file buffer and close it before the rename. No fsync: the rename
        // keeps a run that stops midway from replacing a finished log, and a log lost
        // to a power cut is its scenario run again (an fsync cost the 300 s run 35 ms
        // of its second).
        if let Some(w) = self.writer.take() {
            w.into_inner().into_inner().map_err(|e| LogError::Io {
                path: self.path.clone(),
                source: e.into_error(),
            })?;
        }
        if let Some(temp) = self.temp.take() {
            std::fs::rename(&temp, &self.path).map_err(|source| LogError::Io {
                path: self.path.clone(),
                source,
            })?;
        }
        Ok(self.path.clone())
    }
}

/// One logged message: simulated time in s and its fields by name.
pub type Record = (f64, BTreeMap<String, f64>);

/// One topic of a log read back: tick times and each field's values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TopicData {
    /// Log times, s.
    pub t: Vec<f64>,
    /// Values of each field, one per message (JSON `null` reads as NaN).
    pub fields: BTreeMap<String, Vec<f64>>,
}

/// A whole log read back, up to where it is damaged.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogContents {
    /// Every topic, by name.
    pub topics: BTreeMap<String, TopicData>,
    /// Messages read.
    pub messages: usize,
    /// Why reading stopped before the end of the file (`None`: it read to the end).
    pub damage: Option<String>,
    /// The metadata records, by name (those before the damage).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// The records of `bytes` a reader of softctl's logs needs, copied, up to the first
/// that is not well formed: the header, schemas, channels, messages, chunks and
/// metadata of the data section, each checked against the MCAP layout (every length
/// within its record, a chunk's decompressed size at most 1000 times its compressed
/// records and under 4 GiB). The summary section is left out (the messages are all
/// in the data section). A damaged log is read up to the damage: the mcap reader
/// would otherwise trust a corrupted length and try to allocate it.
fn sound_records(bytes: &[u8]) -> (Vec<u8>, Option<String>) {
    let magic = mcap::MAGIC.len();
    let mut out = mcap::MAGIC.to_vec();
    if bytes.len() < magic {
        return (out, None);
    }
    let u64_at = |b: &[u8], at: usize| -> Option<u64> {
        b.get(at..at + 8)
            .map(|s| u64::from_le_bytes(s.try_into().expect("eight bytes")))
    };
    let u32_at = |b: &[u8], at: usize| -> Option<usize> {
        b.get(at..at + 4)
            .map(|s| u32::from_le_bytes(s.try_into().expect("four bytes")) as usize)
    };
    // A u32-prefixed string or map at `at` within `body`: the offset after it.
    let prefixed = |body: &[u8], at: usize| -> Option<usize> {
        let n = u32_at(body, at)?;
        (at + 4 + n <= body.len()).then_some(at + 4 + n)
    };
    let mut at = magic;
    loop {
        let rest = &bytes[at..];
        if rest.is_empty() {
            let why = format!("the log ends at byte {at} without its summary (cut short)");
            return (out, Some(why));
        }
        let cut = || {
            Some(format!(
                "the log is cut short at byte {at}, inside a record"
            ))
        };
        let (Some(&op), Some(len)) = (bytes.get(at), u64_at(bytes, at + 1)) else {
            return (out, cut());
        };
        let body_at = at + 9;
        if len > (bytes.len().saturating_sub(body_at)) as u64 {
            return (out, cut());
        }
        let body = &bytes[body_at..body_at + len as usize];
        let well_formed = match op {
            // Header: profile, library.
            0x01 => prefixed(body, 0).and_then(|k| prefixed(body, k)).is_some(),
            // Schema: id u16, name, encoding, data.
            0x03 => prefixed(body, 2)
                .and_then(|k| prefixed(body, k))
                .and_then(|k| prefixed(body, k))
                .is_some(),
            // Channel: id u16, schema id u16, topic, encoding, metadata map.
            0x04 => prefixed(body, 4)
                .and_then(|k| prefixed(body, k))
                .and_then(|k| prefixed(body, k))
                .is_some(),
            // Message: channel u16, sequence u32, two times u64, data to the end.
            0x05 => body.len() >= 22,
            // Chunk: start, end, uncompressed size, crc, compression, records; its
            // records decompressed and checked against the CRC before anything
            // parses them.
            0x06 => (|| {
                let uncompressed = u64_at(body, 16)?;
                let crc = u32_at(body, 24)? as u32;
                let c_len = u32_at(body, 28)?;
                let compression = body.get(32..32 + c_len)?;
                let records = u64_at(body, 32 + c_len)?;
                let records_ok = records <= (body.len().saturating_sub(40 + c_len)) as u64;
                let size_ok = uncompressed <= (1u64 << 32)
                    && uncompressed <= records.saturating_mul(1000).max(1 << 20);
                if !(records_ok && size_ok) {
                    return Some(false);
                }
                let data = &body[40 + c_len..40 + c_len + records as usize];
                let plain = match compression {
                    b"" => data.to_vec(),
                    b"zstd" => zstd::bulk::decompress(data, uncompressed as usize).ok()?,
                    _ => return Some(false),
                };
                Some(
                    plain.len() as u64 == uncompressed
                        && (crc == 0 || crc32fast::hash(&plain) == crc),
                )
            })()
            .unwrap_or(false),
            // Metadata: name, map.
            0x0C => prefixed(body, 0).and_then(|k| prefixed(body, k)).is_some(),
            // Data end: the summary follows; nothing after it is needed, but a file
            // that does not end with the closing magic was cut short in it.
            0x0F => {
                let complete = bytes.len() >= 2 * magic && bytes.ends_with(mcap::MAGIC);
                let why = (!complete)
                    .then(|| "the log's summary is cut short (every message is there)".into());
                return (out, why);
            }
            // Message indexes, attachments and the rest: not needed, skipped.
            _ => true,
        };
        if !well_formed {
            return (
                out,
                Some(format!("a damaged record (op {op:#04x}) at byte {at}")),
            );
        }
        if matches!(op, 0x01 | 0x03 | 0x04 | 0x05 | 0x06 | 0x0C) {
            out.extend_from_slice(&bytes[at..body_at + len as usize]);
        }
        at = body_at + len as usize;
    }
}

/// The sound records of the log at `path` ([`sound_records`]) and where it is damaged;
/// a file that does not start as MCAP is an error.
fn read_sound(path: &Path) -> Result<(Vec<u8>, Option<String>), LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(LogError::Mcap {
            path: path.to_path_buf(),
            source: mcap::McapError::BadMagic,
        });
    }
    Ok(sound_records(&bytes))
}

/// The metadata records of the log at `path`, by name, read up to any damage.
pub fn read_metadata(
    path: impl AsRef<Path>,
) -> Result<BTreeMap<String, BTreeMap<String, String>>, LogError> {
    let path = path.as_ref();
    let (sound, _) = read_sound(path)?;
    metadata_of(path, &sound)
}

/// The metadata records of checked log bytes (chunks are skipped, not decompressed).
fn metadata_of(
    path: &Path,
    sound: &[u8],
) -> Result<BTreeMap<String, BTreeMap<String, String>>, LogError> {
    let reader = mcap::read::LinearReader::new_with_options(
        sound,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .map_err(|source| LogError::Mcap {
        path: path.to_path_buf(),
        source,
    })?;
    let mut out = BTreeMap::new();
    for record in reader {
        match record {
            Ok(mcap::records::Record::Metadata(m)) => {
                out.insert(m.name, m.metadata);
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    Ok(out)
}

/// JSON schemas whose messages are nested objects, not rows of numbers (the 3D frames
/// were JSON in logs written before they moved to CDR; those logs still read).
const NESTED_SCHEMAS: [&str; 2] = ["foxglove.FrameTransforms", "foxglove.SceneUpdate"];

/// How a channel's messages are read into columns.
enum Columns {
    /// JSON objects of numbers (and `null`).
    Json,
    /// CDR messages of these `float64` fields.
    Float64(Vec<String>),
    /// Nested messages (the 3D frames and scene): only their times are kept.
    TimesOnly,
}

impl Columns {
    fn of(channel: &mcap::Channel) -> Columns {
        let schema = channel.schema.as_deref();
        if channel.message_encoding == "cdr" {
            match schema.filter(|s| s.encoding == "ros2msg") {
                Some(s) => float64_fields(&s.data).map_or(Columns::TimesOnly, Columns::Float64),
                None => Columns::TimesOnly,
            }
        } else if schema.is_some_and(|s| NESTED_SCHEMAS.contains(&s.name.as_str())) {
            Columns::TimesOnly
        } else {
            Columns::Json
        }
    }

    /// The message's values by name, `None` if it is not a message of this channel.
    fn row<'a>(&'a self, data: &'a [u8]) -> Option<FlatRow<'a>> {
        match self {
            Columns::Json => serde_json::from_slice::<FlatRow>(data).ok(),
            Columns::Float64(names) => Some(FlatRow(
                names
                    .iter()
                    .map(|n| std::borrow::Cow::Borrowed(n.as_str()))
                    .zip(float64_values(data, names.len())?.map(FlatValue::Number))
                    .collect(),
            )),
            Columns::TimesOnly => Some(FlatRow(Vec::new())),
        }
    }
}

/// One message's top-level entries, read without building a JSON tree.
struct FlatRow<'a>(Vec<(std::borrow::Cow<'a, str>, FlatValue)>);

/// A key, borrowed from the message unless it holds escapes.
struct Key<'a>(std::borrow::Cow<'a, str>);

impl<'de: 'a, 'a> serde::Deserialize<'de> for Key<'a> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<'a>(std::marker::PhantomData<&'a ()>);
        impl<'de: 'a, 'a> serde::de::Visitor<'de> for V<'a> {
            type Value = Key<'a>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a string")
            }
            fn visit_borrowed_str<E>(self, v: &'de str) -> Result<Key<'a>, E> {
                Ok(Key(std::borrow::Cow::Borrowed(v)))
            }
            fn visit_str<E>(self, v: &str) -> Result<Key<'a>, E> {
                Ok(Key(std::borrow::Cow::Owned(v.to_string())))
            }
        }
        d.deserialize_str(V(std::marker::PhantomData))
    }
}

/// A top-level value: a number, null, or anything else (skipped).
enum FlatValue {
    Number(f64),
    Null,
    Other,
}

impl<'de> serde::Deserialize<'de> for FlatValue {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = FlatValue;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a JSON value")
            }
            fn visit_f64<E>(self, v: f64) -> Result<FlatValue, E> {
                Ok(FlatValue::Number(v))
            }
            fn visit_u64<E>(self, v: u64) -> Result<FlatValue, E> {
                Ok(FlatValue::Number(v as f64))
            }
            fn visit_i64<E>(self, v: i64) -> Result<FlatValue, E> {
                Ok(FlatValue::Number(v as f64))
            }
            fn visit_unit<E>(self) -> Result<FlatValue, E> {
                Ok(FlatValue::Null)
            }
            fn visit_bool<E>(self, _: bool) -> Result<FlatValue, E> {
                Ok(FlatValue::Other)
            }
            fn visit_str<E>(self, _: &str) -> Result<FlatValue, E> {
                Ok(FlatValue::Other)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<FlatValue, A::Error> {
                while a.next_element::<serde::de::IgnoredAny>()?.is_some() {}
                Ok(FlatValue::Other)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<FlatValue, A::Error> {
                while a
                    .next_entry::<serde::de::IgnoredAny, serde::de::IgnoredAny>()?
                    .is_some()
                {}
                Ok(FlatValue::Other)
            }
        }
        d.deserialize_any(V)
    }
}

impl<'de: 'a, 'a> serde::Deserialize<'de> for FlatRow<'a> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<'a>(std::marker::PhantomData<&'a ()>);
        impl<'de: 'a, 'a> serde::de::Visitor<'de> for V<'a> {
            type Value = FlatRow<'a>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<FlatRow<'a>, A::Error> {
                let mut row = Vec::new();
                while let Some(Key(key)) = a.next_key::<Key<'de>>()? {
                    row.push((key, a.next_value::<FlatValue>()?));
                }
                Ok(FlatRow(row))
            }
        }
        d.deserialize_map(V(std::marker::PhantomData))
    }
}

/// Reads every topic of the log at `path`. A file cut short (a killed run) or damaged
/// is read up to the damage, which [`LogContents::damage`] describes; a file that does
/// not start as MCAP is an error.
pub fn read_log(path: impl AsRef<Path>) -> Result<LogContents, LogError> {
    let path = path.as_ref();
    let (sound, damage) = read_sound(path)?;
    let stream =
        mcap::MessageStream::new_with_options(&sound, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|source| LogError::Mcap {
            path: path.to_path_buf(),
            source,
        })?;
    let mut out = LogContents {
        damage,
        metadata: metadata_of(path, &sound)?,
        ..LogContents::default()
    };
    let mut columns: BTreeMap<u16, Columns> = BTreeMap::new();
    for message in stream {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                out.damage = Some(chain(&e));
                break;
            }
        };
        let how = columns
            .entry(message.channel.id)
            .or_insert_with(|| Columns::of(&message.channel));
        let Some(row) = how.row(&message.data) else {
            out.damage = Some(format!(
                "topic {}: a message is not a message of numbers",
                message.channel.topic
            ));
            break;
        };
        let topic = out.topics.entry(message.channel.topic.clone()).or_default();
        let k = topic.t.len();
        topic.t.push(message.log_time as f64 * 1e-9);
        for (name, v) in row.0 {
            // Numbers (and null for a value not available); nested values are not
            // columns.
            let value = match v {
                FlatValue::Number(x) => x,
                FlatValue::Null => f64::NAN,
                FlatValue::Other => continue,
            };
            let column = match topic.fields.get_mut(name.as_ref()) {
                Some(c) => c,
                None => topic
                    .fields
                    .entry(name.into_owned())
                    .or_insert_with(|| vec![f64::NAN; k]),
            };
            column.resize(k, f64::NAN);
            column.push(value);
        }
        for column in topic.fields.values_mut() {
            column.resize(k + 1, f64::NAN);
        }
        out.messages += 1;
    }
    if out.messages == 0 && out.damage.is_some() {
        return Err(LogError::Message {
            path: path.to_path_buf(),
            topic: String::new(),
            index: 0,
        });
    }
    Ok(out)
}

/// Reads every message of `topic` in `path` in log order (JSON `null` reads as NaN; the
/// 3D frames and scene, which hold no numbers by name, read as empty records).
pub fn read_topic(path: impl AsRef<Path>, topic: &str) -> Result<Vec<Record>, LogError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mcap_err = |source| LogError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    let mut out = Vec::new();
    let mut how = None;
    for message in mcap::MessageStream::new(&bytes).map_err(mcap_err)? {
        let message = message.map_err(mcap_err)?;
        if message.channel.topic != topic {
            continue;
        }
        let bad = || LogError::Message {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            index: out.len(),
        };
        let how: &Columns = how.get_or_insert_with(|| Columns::of(&message.channel));
        let row = how.row(&message.data).ok_or_else(bad)?;
        let mut fields = BTreeMap::new();
        for (k, v) in row.0 {
            let x = match v {
                FlatValue::Number(x) => x,
                FlatValue::Null => f64::NAN,
                FlatValue::Other => return Err(bad()),
            };
            fields.insert(k.into_owned(), x);
        }
        out.push((message.log_time as f64 * 1e-9, fields));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_round_trips_through_mcap() {
        let dir = std::env::temp_dir().join(format!("softctl-log-{}", std::process::id()));
        let path = dir.join("nested/run.mcap");
        let mut log = McapLog::create(&path).unwrap();
        let a = log
            .channel("/a", "softctl.A", &[("x", "m"), ("y", "rad")])
            .unwrap();
        let b = log.channel("/b", "softctl.B", &[("u", "Pa")]).unwrap();
        for k in 0..100 {
            let t = k as f64 * 0.01;
            log.write(a, t, &[t.sin(), -1.0 / 3.0 * k as f64]).unwrap();
            if k % 10 == 0 {
                log.write(b, t, &[if k == 50 { f64::NAN } else { 1e5 + k as f64 }])
                    .unwrap();
            }
        }
        assert!(matches!(
            log.write(a, 1.0, &[1.0]),
            Err(LogError::FieldCount { .. })
        ));
        let path = log.finish().unwrap();
        let a_msgs = read_topic(&path, "/a").unwrap();
        assert_eq!(a_msgs.len(), 100);
        for (k, (t, f)) in a_msgs.iter().enumerate() {
            let tk = k as f64 * 0.01;
            assert!((t - tk).abs() < 1e-9);
            // A CDR float64 is the value's bytes: values come back exactly.
            assert_eq!(f["x"], tk.sin());
            assert_eq!(f["y"], -1.0 / 3.0 * k as f64);
        }
        let b_msgs = read_topic(&path, "/b").unwrap();
        assert_eq!(b_msgs.len(), 10);
        assert!(b_msgs[5].1["u"].is_nan());
        assert_eq!(b_msgs[9].1["u"], 1e5 + 90.0);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_numeric_channel_is_a_ros2_message_of_float64_fields_in_cdr() {
        let fields = [("q_rad", "rad"), ("p_plus_pa", "Pa gauge")];
        let definition = float64_definition(&fields);
        assert_eq!(
            definition,
            "float64 q_rad  # rad\nfloat64 p_plus_pa  # Pa gauge\n"
        );
        assert_eq!(
            float64_fields(definition.as_bytes()).unwrap(),
            ["q_rad", "p_plus_pa"]
        );
        assert_eq!(ros2_type("softctl.GrubState"), "softctl_msgs/msg/GrubState");
        // The 3D frames' definition is nested: it has no float64 columns by name.
        let frames = crate::engine::FRAME_TRANSFORMS_DEFINITION.as_bytes();
        assert!(float64_fields(frames).is_none());
        assert!(float64_fields(b"float64 x\nint32 n\n").is_none());
        // Header, then the values' bytes; any other length or header is refused.
        let mut data = CDR_LE.to_vec();
        data.extend_from_slice(&1.5f64.to_le_bytes());
        data.extend_from_slice(&f64::NAN.to_le_bytes());
        let v: Vec<f64> = float64_values(&data, 2).unwrap().collect();
        assert_eq!(v[0], 1.5);
        assert!(v[1].is_nan());
        assert!(float64_values(&data, 3).is_none());
        assert!(float64_values(&data[..data.len() - 1], 2).is_none());
        data[1] = 0x00; // big-endian CDR, which this module never writes
        assert!(float64_values(&data, 2).is_none());
    }

    #[test]
    fn a_log_cut_short_reads_up_to_the_cut() {
        let dir = std::env::temp_dir().join(format!("softctl-cut-{}", std::process::id()));
        let path = dir.join("run.mcap");
        let mut log = McapLog::create(&path).unwrap();
        let a = log.channel("/a", "softctl.A", &[("x", "m")]).unwrap();
        for k in 0..3000 {
            log.write(a, k as f64 * 0.01, &[k as f64]).unwrap();
            if k % 100 == 99 {
                log.flush().unwrap();
            }
        }
        log.finish().unwrap();
        let whole = read_log(&path).unwrap();
        assert_eq!((whole.messages, whole.damage.clone()), (3000, None));
        assert_eq!(whole.topics["/a"].fields["x"][1234], 1234.0);
        let bytes = std::fs::read(&path).unwrap();
        for cut in [bytes.len() / 3, bytes.len() / 2, bytes.len() - 7] {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let part = read_log(&path).unwrap();
            assert!(part.damage.is_some(), "cut at {cut}");
            let x = &part.topics["/a"].fields["x"];
            assert!(
                x.len() >= 100 && x.len() < 3000 || cut > bytes.len() - 100,
                "{}",
                x.len()
            );
            assert!(x.iter().enumerate().all(|(k, v)| *v == k as f64));
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn reading_a_missing_or_broken_file_names_it() {
        let e = read_topic("/nonexistent/run.mcap", "/a").unwrap_err();
        assert!(e.to_string().starts_with("/nonexistent/run.mcap"), "{e}");
        let path = std::env::temp_dir().join(format!("softctl-broken-{}.mcap", std::process::id()));
        std::fs::write(&path, b"not an mcap file").unwrap();
        let e = read_topic(&path, "/a").unwrap_err();
        assert!(matches!(e, LogError::Mcap { .. }), "{e}");
        std::fs::remove_file(path).unwrap();
    }
}
