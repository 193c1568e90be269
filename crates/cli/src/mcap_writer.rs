//! The MCAP writer under [`crate::log`]: each record built in memory and written with
//! one call, each message one copy into the open chunk, each chunk one zstd call and
//! one CRC.
//!
//! The mcap crate's writer streams a message's fields one by one through its CRC and
//! zstd layers (seven writes a message); on the 300 s King Louie run that cost about
//! 3 400 instructions a message, 9 % of the whole run. This writer lays out the same
//! file the MCAP specification describes (<https://mcap.dev/spec>), as the mcap crate
//! does; the mcap crate reads it back (the tests here and every test that reads a log),
//! and so does Python's `mcap` (`tests/python/test_log_schemas.py`):
//!
//! - the magic and the header (profile, library);
//! - the data section: schemas and channels as they are added, metadata and
//!   attachments where they are written (outside chunks), and chunks of messages
//!   (zstd at a fast level, the CRC of their uncompressed records), each followed by a
//!   message index per channel;
//! - the data end with the CRC of every byte before it;
//! - the summary: schemas, channels, statistics, chunk, attachment and metadata
//!   indexes, then an offset per group and the footer with the summary's CRC, and the
//!   magic again.

use mcap::records::op;
use mcap::MAGIC;
use std::collections::BTreeMap;
use std::io::{self, Write};

/// A chunk is closed when its records reach this size even if nobody flushes (the
/// log closes one every simulated second, well under it).
const CHUNK_LIMIT: usize = 4 << 20;

/// zstd's level for chunks, one of its fast levels: the log is written while the run
/// goes. On the King Louie pick-and-place's first 220 s (log on) the whole run took
/// 4.758 G instructions at level 1 (10.24 MB), 4.679 G at −1 (10.44 MB) and 4.566 G
/// at −3 (10.83 MB): −3 buys 4 % of the run for 6 % more file.
const ZSTD_LEVEL: i32 = -3;

/// Little-endian fields, as MCAP lays them out.
trait Put {
    fn u16(&mut self, v: u16);
    fn u32(&mut self, v: u32);
    fn u64(&mut self, v: u64);
    /// A string: its `u32` length, then its bytes.
    fn string(&mut self, s: &str);
    /// A `map<string, string>`: its `u32` length in bytes, then key and value strings.
    fn string_map(&mut self, map: &BTreeMap<String, String>);
    /// A `map<u16, u64>`: its `u32` length in bytes, then the pairs.
    fn id_map(&mut self, map: &BTreeMap<u16, u64>);
    /// A record: its opcode, its `u64` length, then what `content` writes.
    fn record(&mut self, opcode: u8, content: impl FnOnce(&mut Self));
}

impl Put for Vec<u8> {
    fn u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.extend_from_slice(s.as_bytes());
    }
    fn string_map(&mut self, map: &BTreeMap<String, String>) {
        let bytes: usize = map.iter().map(|(k, v)| 8 + k.len() + v.len()).sum();
        self.u32(bytes as u32);
        for (k, v) in map {
            self.string(k);
            self.string(v);
        }
    }
    fn id_map(&mut self, map: &BTreeMap<u16, u64>) {
        self.u32(10 * map.len() as u32);
        for (k, v) in map {
            self.u16(*k);
            self.u64(*v);
        }
    }
    fn record(&mut self, opcode: u8, content: impl FnOnce(&mut Self)) {
        self.push(opcode);
        let at = self.len();
        self.u64(0);
        content(self);
        let len = (self.len() - at - 8) as u64;
        self[at..at + 8].copy_from_slice(&len.to_le_bytes());
    }
}

/// An MCAP file being written to `W`.
pub struct Writer<W: Write> {
    out: W,
    /// Bytes written so far (the next record's offset).
    position: u64,
    /// CRC of every byte written so far (the data section's, until the data end).
    data_crc: crc32fast::Hasher,
    /// A record being built.
    scratch: Vec<u8>,
    /// The open chunk's records, uncompressed.
    chunk: Vec<u8>,
    /// The open chunk's first and last log time.
    chunk_times: Option<(u64, u64)>,
    /// The open chunk's messages per channel id: log time and offset in `chunk`.
    chunk_messages: Vec<Vec<(u64, u64)>>,
    compressor: zstd::bulk::Compressor<'static>,
    compressed: Vec<u8>,
    /// The summary's groups, built as the file goes.
    schemas: Vec<u8>,
    channels: Vec<u8>,
    chunk_indexes: Vec<u8>,
    attachment_indexes: Vec<u8>,
    metadata_indexes: Vec<u8>,
    /// Statistics.
    schema_count: u16,
    channel_count: u16,
    attachment_count: u32,
    metadata_count: u32,
    chunk_count: u32,
    message_times: Option<(u64, u64)>,
    channel_message_counts: BTreeMap<u16, u64>,
    finished: bool,
}

impl<W: Write> Writer<W> {
    /// Starts a file on `out`: the magic and the header.
    pub fn new(out: W, profile: &str, library: &str) -> io::Result<Self> {
        let mut w = Writer {
            out,
            position: 0,
            data_crc: crc32fast::Hasher::new(),
            scratch: Vec::new(),
            chunk: Vec::new(),
            chunk_times: None,
            chunk_messages: Vec::new(),
            compressor: zstd::bulk::Compressor::new(ZSTD_LEVEL)?,
            compressed: Vec::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            schema_count: 0,
            channel_count: 0,
            attachment_count: 0,
            metadata_count: 0,
            chunk_count: 0,
            message_times: None,
            channel_message_counts: BTreeMap::new(),
            finished: false,
        };
        w.scratch.extend_from_slice(MAGIC);
        w.scratch.record(op::HEADER, |o| {
            o.string(profile);
            o.string(library);
        });
        w.emit_scratch()?;
        Ok(w)
    }

    /// Writes `bytes` to the file, counting them into the position and the CRC.
    fn emit(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.data_crc.update(bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }

    /// Writes the bytes built in `scratch` (kept there until the next build clears it).
    fn emit_scratch(&mut self) -> io::Result<()> {
        let scratch = std::mem::take(&mut self.scratch);
        let r = self.emit(&scratch);
        self.scratch = scratch;
        r
    }

    /// Writes one record outside any chunk (the open one closed first) and returns its
    /// offset and length; its bytes stay in `scratch`.
    fn write_record(
        &mut self,
        opcode: u8,
        content: impl FnOnce(&mut Vec<u8>),
    ) -> io::Result<(u64, u64)> {
        self.finish_chunk()?;
        let offset = self.position;
        self.scratch.clear();
        self.scratch.record(opcode, content);
        self.emit_scratch()?;
        Ok((offset, self.scratch.len() as u64))
    }

    /// Adds a schema (ids from 1; 0 means none): written now, and in the summary.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        self.schema_count = self
            .schema_count
            .checked_add(1)
            .ok_or_else(|| io::Error::other("more than 65535 schemas"))?;
        let id = self.schema_count;
        self.write_record(op::SCHEMA, |o| {
            o.u16(id);
            o.string(name);
            o.string(encoding);
            o.u32(data.len() as u32);
            o.extend_from_slice(data);
        })?;
        self.schemas.extend_from_slice(&self.scratch);
        Ok(id)
    }

    /// Adds a channel (ids from 0) on `topic` of `message_encoding` messages under
    /// schema `schema_id`: written now, and in the summary.
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
    ) -> io::Result<u16> {
        let id = self.channel_count;
        self.channel_count = id
            .checked_add(1)
            .ok_or_else(|| io::Error::other("more than 65535 channels"))?;
        self.write_record(op::CHANNEL, |o| {
            o.u16(id);
            o.u16(schema_id);
            o.string(topic);
            o.string(message_encoding);
            o.string_map(&BTreeMap::new());
        })?;
        self.channels.extend_from_slice(&self.scratch);
        self.chunk_messages.push(Vec::new());
        Ok(id)
    }

    /// Adds a message to the open chunk (log and publish time `log_time`, ns), closing
    /// the chunk if it has grown past its limit.
    pub fn write_message(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        data: &[u8],
    ) -> io::Result<()> {
        let Some(index) = self.chunk_messages.get_mut(usize::from(channel)) else {
            return Err(io::Error::other(format!("no channel {channel}")));
        };
        index.push((log_time, self.chunk.len() as u64));
        let c = &mut self.chunk;
        c.push(op::MESSAGE);
        c.u64(22 + data.len() as u64);
        c.u16(channel);
        c.u32(sequence);
        c.u64(log_time);
        c.u64(log_time);
        c.extend_from_slice(data);
        self.chunk_times = Some(match self.chunk_times {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        *self.channel_message_counts.entry(channel).or_insert(0) += 1;
        if self.chunk.len() >= CHUNK_LIMIT {
            self.finish_chunk()?;
        }
        Ok(())
    }

    /// Writes a metadata record `name` (outside any chunk), indexed in the summary.
    pub fn write_metadata(
        &mut self,
        name: &str,
        entries: &BTreeMap<String, String>,
    ) -> io::Result<()> {
        let (offset, length) = self.write_record(op::METADATA, |o| {
            o.string(name);
            o.string_map(entries);
        })?;
        self.metadata_count += 1;
        self.metadata_indexes.record(op::METADATA_INDEX, |o| {
            o.u64(offset);
            o.u64(length);
            o.string(name);
        });
        Ok(())
    }

    /// Writes an attachment (outside any chunk, log and create time 0), indexed in the
    /// summary.
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> io::Result<()> {
        let (offset, length) = self.write_record(op::ATTACHMENT, |o| {
            let start = o.len();
            o.u64(0);
            o.u64(0);
            o.string(name);
            o.string(media_type);
            o.u64(data.len() as u64);
            o.extend_from_slice(data);
            let crc = crc32fast::hash(&o[start..]);
            o.u32(crc);
        })?;
        self.attachment_count += 1;
        self.attachment_indexes.record(op::ATTACHMENT_INDEX, |o| {
            o.u64(offset);
            o.u64(length);
            o.u64(0);
            o.u64(0);
            o.u64(data.len() as u64);
            o.string(name);
            o.string(media_type);
        });
        Ok(())
    }

    /// Closes the open chunk, if it holds anything: the chunk record (its records
    /// compressed), then a message index per channel with messages in it.
    pub fn finish_chunk(&mut self) -> io::Result<()> {
        let Some((start, end)) = self.chunk_times.take() else {
            return Ok(());
        };
        self.message_times = Some(match self.message_times {
            None => (start, end),
            Some((a, b)) => (a.min(start), b.max(end)),
        });
        let crc = crc32fast::hash(&self.chunk);
        self.compressed.clear();
        self.compressed
            .reserve(zstd::zstd_safe::compress_bound(self.chunk.len()));
        self.compressor
            .compress_to_buffer(&self.chunk, &mut self.compressed)?;
        let chunk_start = self.position;
        let (uncompressed, compressed) = (self.chunk.len() as u64, self.compressed.len() as u64);
        // The chunk's fixed fields, then its records straight from the buffer.
        self.scratch.clear();
        self.scratch.push(op::CHUNK);
        self.scratch.u64(8 + 8 + 8 + 4 + (4 + 4) + 8 + compressed);
        self.scratch.u64(start);
        self.scratch.u64(end);
        self.scratch.u64(uncompressed);
        self.scratch.u32(crc);
        self.scratch.string("zstd");
        self.scratch.u64(compressed);
        self.emit_scratch()?;
        let records = std::mem::take(&mut self.compressed);
        let r = self.emit(&records);
        self.compressed = records;
        r?;
        let chunk_length = self.position - chunk_start;
        let index_start = self.position;
        self.scratch.clear();
        let mut offsets = BTreeMap::new();
        for (channel, messages) in self.chunk_messages.iter_mut().enumerate() {
            if messages.is_empty() {
                continue;
            }
            offsets.insert(channel as u16, index_start + self.scratch.len() as u64);
            self.scratch.record(op::MESSAGE_INDEX, |o| {
                o.u16(channel as u16);
                o.u32(16 * messages.len() as u32);
                for (t, at) in messages.iter() {
                    o.u64(*t);
                    o.u64(*at);
                }
            });
            messages.clear();
        }
        let index_length = self.scratch.len() as u64;
        self.emit_scratch()?;
        self.chunk_indexes.record(op::CHUNK_INDEX, |o| {
            o.u64(start);
            o.u64(end);
            o.u64(chunk_start);
            o.u64(chunk_length);
            o.id_map(&offsets);
            o.u64(index_length);
            o.string("zstd");
            o.u64(compressed);
            o.u64(uncompressed);
        });
        self.chunk_count += 1;
        self.chunk.clear();
        Ok(())
    }

    /// Closes the open chunk and writes it and everything before it through to `W`.
    pub fn flush(&mut self) -> io::Result<()> {
        self.finish_chunk()?;
        self.out.flush()
    }

    /// Ends the file: the last chunk, the data end, the summary, its offsets, the
    /// footer and the magic. Nothing can be written after it.
    pub fn finish(&mut self) -> io::Result<()> {
        if self.finished {
            return Ok(());
        }
        self.finish_chunk()?;
        let data_crc = self.data_crc.clone().finalize();
        self.scratch.clear();
        self.scratch.record(op::DATA_END, |o| o.u32(data_crc));
        self.emit_scratch()?;
        self.finished = true;

        let summary_start = self.position;
        let mut tail = Vec::new();
        let mut groups = Vec::new();
        let (message_start, message_end) = self.message_times.unwrap_or((0, 0));
        let mut statistics = Vec::new();
        statistics.record(op::STATISTICS, |o| {
            o.u64(self.channel_message_counts.values().sum());
            o.u16(self.schema_count);
            o.u32(u32::from(self.channel_count));
            o.u32(self.attachment_count);
            o.u32(self.metadata_count);
            o.u32(self.chunk_count);
            o.u64(message_start);
            o.u64(message_end);
            o.id_map(&self.channel_message_counts);
        });
        for (opcode, group) in [
            (op::SCHEMA, &self.schemas),
            (op::CHANNEL, &self.channels),
            (op::STATISTICS, &statistics),
            (op::CHUNK_INDEX, &self.chunk_indexes),
            (op::ATTACHMENT_INDEX, &self.attachment_indexes),
            (op::METADATA_INDEX, &self.metadata_indexes),
        ] {
            if group.is_empty() {
                continue;
            }
            groups.push((
                opcode,
                summary_start + tail.len() as u64,
                group.len() as u64,
            ));
            tail.extend_from_slice(group);
        }
        let summary_offset_start = summary_start + tail.len() as u64;
        for (opcode, start, length) in groups {
            tail.record(op::SUMMARY_OFFSET, |o| {
                o.push(opcode);
                o.u64(start);
                o.u64(length);
            });
        }
        // The footer's CRC covers the summary through its own offset fields.
        tail.push(op::FOOTER);
        tail.u64(8 + 8 + 4);
        tail.u64(summary_start);
        tail.u64(summary_offset_start);
        let crc = crc32fast::hash(&tail);
        tail.u32(crc);
        tail.extend_from_slice(MAGIC);
        self.emit(&tail)?;
        self.out.flush()
    }

    /// The stream written to (finish first for a complete file).
    pub fn into_inner(self) -> W {
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::borrow::Cow;

    /// A file of two channels over three chunks, a metadata record and an attachment.
    fn sample() -> Vec<u8> {
        let mut w = Writer::new(Vec::new(), "", "softctl test").unwrap();
        let s = w
            .add_schema("a_msgs/msg/A", "ros2msg", b"float64 x\n")
            .unwrap();
        let a = w.add_channel(s, "/a", "cdr").unwrap();
        let t = w.add_schema("b", "jsonschema", b"{}").unwrap();
        let b = w.add_channel(t, "/b", "json").unwrap();
        let mut entries = BTreeMap::new();
        entries.insert("robot".to_string(), "grub".to_string());
        w.write_metadata("softctl", &entries).unwrap();
        w.attach("scenario.toml", "application/toml", b"robot = \"grub\"\n")
            .unwrap();
        for k in 0..30u32 {
            w.write_message(a, k, 1000 * u64::from(k), &f64::from(k).to_le_bytes())
                .unwrap();
            if k % 3 == 0 {
                w.write_message(b, k / 3, 1000 * u64::from(k) + 1, b"{\"k\":1}")
                    .unwrap();
            }
            if k % 10 == 9 {
                w.flush().unwrap();
            }
        }
        w.finish().unwrap();
        w.into_inner()
    }

    /// The mcap crate reads the file back as written: the summary (statistics, three
    /// chunk indexes, the schemas and channels), every message in order, each chunk's
    /// message indexes pointing at its messages, the metadata and the attachment
    /// through their indexes, and every CRC checks.
    #[test]
    fn the_mcap_crate_reads_it_back() {
        let bytes = sample();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!(
            (stats.message_count, stats.schema_count, stats.channel_count),
            (40, 2, 2)
        );
        assert_eq!(
            (
                stats.chunk_count,
                stats.attachment_count,
                stats.metadata_count
            ),
            (3, 1, 1)
        );
        assert_eq!(
            (stats.message_start_time, stats.message_end_time),
            (0, 29_000)
        );
        assert_eq!(stats.channel_message_counts.get(&0), Some(&30));
        assert_eq!(stats.channel_message_counts.get(&1), Some(&10));
        assert_eq!(summary.chunk_indexes.len(), 3);
        assert_eq!(summary.channels[&1].topic, "/b");
        assert_eq!(
            summary.channels[&0].schema.as_ref().unwrap().name,
            "a_msgs/msg/A"
        );

        let messages: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        assert_eq!(messages.len(), 40);
        let xs: Vec<f64> = messages
            .iter()
            .filter(|m| m.channel.topic == "/a")
            .map(|m| f64::from_le_bytes(m.data[..8].try_into().unwrap()))
            .collect();
        assert_eq!(xs, (0..30).map(f64::from).collect::<Vec<_>>());

        let mut indexed = 0;
        for chunk in &summary.chunk_indexes {
            let indexes = summary.read_message_indexes(&bytes, chunk).unwrap();
            for (channel, entries) in indexes {
                for e in entries {
                    let m = summary.seek_message(&bytes, chunk, &e).unwrap();
                    assert_eq!((m.channel.id, m.log_time), (channel.id, e.log_time));
                    indexed += 1;
                }
            }
        }
        assert_eq!(indexed, 40);

        let meta = &summary.metadata_indexes[0];
        let record = mcap::read::metadata(&bytes, meta).unwrap();
        assert_eq!(record.metadata["robot"], "grub");
        let attachment = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
        assert_eq!(attachment.name, "scenario.toml");
        assert_eq!(attachment.data, Cow::Borrowed(&b"robot = \"grub\"\n"[..]));
    }

    /// The CRCs are those of the bytes they cover: the data section's (every byte
    /// before the data end), the summary's, and each chunk's records'.
    #[test]
    fn the_crcs_cover_what_the_specification_says() {
        let bytes = sample();
        let footer = bytes.len() - 8 - 29;
        assert_eq!(bytes[footer], op::FOOTER);
        let u64_at = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap());
        let summary_start = u64_at(footer + 9) as usize;
        let summary_crc = u32::from_le_bytes(bytes[footer + 25..footer + 29].try_into().unwrap());
        assert_eq!(
            crc32fast::hash(&bytes[summary_start..footer + 25]),
            summary_crc
        );
        // The data end is the last record before the summary: 1 + 8 + 4 bytes.
        let data_end = summary_start - 13;
        assert_eq!(bytes[data_end], op::DATA_END);
        let data_crc = u32::from_le_bytes(bytes[data_end + 9..data_end + 13].try_into().unwrap());
        assert_eq!(crc32fast::hash(&bytes[..data_end]), data_crc);
        // A flipped byte inside a chunk's records fails the mcap crate's check.
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let chunk = &summary.chunk_indexes[1];
        let mut damaged = bytes.clone();
        let at = (chunk.chunk_start_offset + chunk.chunk_length) as usize - 3;
        damaged[at] ^= 0x40;
        assert!(mcap::MessageStream::new(&damaged)
            .unwrap()
            .any(|m| m.is_err()));
    }
}
