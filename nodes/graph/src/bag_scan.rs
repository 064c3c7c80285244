//! A bag file read as untrusted input: every length is bounded by what
//! holds it (the file, a chunk) before it is used, every chunk's CRC is
//! checked, and damage is named by its offset and passed over.
//!
//! The mcap crate's readers trust the lengths they read: a MessageIndex
//! length of 2^64-1 panicked (slice index out of range), an inner record
//! length of 2^60 in a chunk with a valid CRC aborted the process on its
//! allocation, a chunk's CRC was never checked, and a reader stops at the
//! first damage. This scanner frames the records itself (MCAP's framing is
//! an opcode, a u64 length and the body), parses the four kinds the graph's
//! bags need (schema, channel, message, metadata) with bounds checks,
//! decompresses a chunk only into the size it states (itself bounded), and
//! after damage looks for the next chunk whose CRC holds, so that `bag
//! recover` keeps every intact chunk before and after it.

use std::collections::BTreeMap;

/// MCAP's magic, at the start and at the end of a complete file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The largest chunk, decompressed, that is read: perpetua writes 1 MiB
/// chunks; other writers' are of a few MiB.
pub const MAX_CHUNK: u64 = 256 << 20;

const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_METADATA: u8 = 0x0c;
const OP_MESSAGE_INDEX: u8 = 0x07;
const OP_DATA_END: u8 = 0x0f;

/// Checks a MessageIndex record's body: a channel id, then a byte array of
/// (log time, offset) pairs that ends the record.
fn message_index(body: &[u8]) -> Result<(), String> {
    let mut b = Body::new(body);
    let _channel = b.u16()?;
    let n = b.u32()?;
    let entries = b.take(u64::from(n))?;
    if entries.len() % 16 != 0 || !b.rest().is_empty() {
        return Err("a MessageIndex record whose entries do not fill it".to_owned());
    }
    Ok(())
}

/// A channel as its record gives it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    /// The schema's id (0: none).
    pub schema_id: u16,
    /// The topic.
    pub topic: String,
    /// Its metadata (rosbag2's `offered_qos_profiles` among them).
    pub metadata: BTreeMap<String, String>,
}

/// A message as stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    /// Its channel's id.
    pub channel_id: u16,
    /// Log time, ns.
    pub log_time: u64,
    /// The serialized message.
    pub data: Vec<u8>,
}

/// Damage found in a file: where, and what.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset in the file.
    pub offset: u64,
    /// What is wrong there.
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "offset {}: {}", self.offset, self.what)
    }
}

/// What a scan of a file found.
#[derive(Debug, Clone, Default)]
pub struct Scan {
    /// Schemas by id: name and text.
    pub schemas: BTreeMap<u16, (String, Vec<u8>)>,
    /// Channels by id.
    pub channels: BTreeMap<u16, Channel>,
    /// Messages, in file order.
    pub messages: Vec<Message>,
    /// Metadata records: name and map.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Damage, in file order (empty: none found).
    pub damage: Vec<Damage>,
    /// Where the file ends before its end (a torn file), if it does.
    pub torn_at: Option<u64>,
    /// Whether its footer and closing magic are there.
    pub footer: bool,
}

impl Scan {
    /// Whether the file is a complete bag, undamaged.
    pub fn complete(&self) -> bool {
        self.footer && self.torn_at.is_none() && self.damage.is_empty()
    }
}

/// A cursor over a record body that fails, instead of panicking, past its end.
struct Body<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Body<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    fn take(&mut self, n: u64) -> Result<&'a [u8], String> {
        let left = (self.bytes.len() - self.at) as u64;
        if n > left {
            return Err(format!("a field of {n} bytes where {left} are left"));
        }
        let n = n as usize;
        let out = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(out)
    }

    fn u16(&mut self) -> Result<u16, String> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().expect("2 bytes")))
    }

    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }

    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }

    fn string(&mut self) -> Result<String, String> {
        let n = self.u32()?;
        String::from_utf8(self.take(u64::from(n))?.to_vec())
            .map_err(|_| "a string that is not UTF-8".to_owned())
    }

    fn map(&mut self) -> Result<BTreeMap<String, String>, String> {
        let n = self.u32()?;
        let mut inner = Body::new(self.take(u64::from(n))?);
        let mut map = BTreeMap::new();
        while inner.at < inner.bytes.len() {
            let k = inner.string()?;
            let v = inner.string()?;
            map.insert(k, v);
        }
        Ok(map)
    }

    fn rest(&mut self) -> &'a [u8] {
        let out = &self.bytes[self.at..];
        self.at = self.bytes.len();
        out
    }
}

/// The records framed in `bytes` from `at`: (offset, opcode, body), or the
/// offset and reason where framing fails.
fn next_record(bytes: &[u8], at: usize) -> Result<(u8, &[u8], usize), String> {
    let left = bytes.len() - at;
    if left < 9 {
        return Err(format!("{left} bytes where a record's opcode and length need 9"));
    }
    let opcode = bytes[at];
    let length = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
    if length > (left - 9) as u64 {
        return Err(format!(
            "a record (opcode 0x{opcode:02x}) of {length} bytes where {} are left",
            left - 9
        ));
    }
    let end = at + 9 + length as usize;
    Ok((opcode, &bytes[at + 9..end], end))
}

/// A chunk's records, decompressed and checked against its CRC.
fn chunk_records(body: &[u8]) -> Result<Vec<u8>, String> {
    let mut b = Body::new(body);
    let _start = b.u64()?;
    let _end = b.u64()?;
    let uncompressed_size = b.u64()?;
    let crc = b.u32()?;
    let compression = b.string()?;
    let length = b.u64()?;
    let records = b.take(length)?;
    if !b.rest().is_empty() {
        return Err("a chunk whose records end before its record does".to_owned());
    }
    if uncompressed_size > MAX_CHUNK {
        return Err(format!(
            "a chunk of {uncompressed_size} bytes decompressed, more than the {MAX_CHUNK} read"
        ));
    }
    let data = match compression.as_str() {
        "" if records.len() as u64 != uncompressed_size => {
            return Err(format!("a chunk of {} bytes where it states {uncompressed_size}", records.len()))
        }
        "" => records.to_vec(),
        "zstd" => zstd::bulk::decompress(records, uncompressed_size as usize)
            .map_err(|e| format!("a zstd chunk that does not decompress: {e}"))?,
        other => return Err(format!("a chunk compressed with {other:?}, which perpetua does not read")),
    };
    if data.len() as u64 != uncompressed_size {
        return Err(format!(
            "a chunk of {} bytes decompressed where it states {uncompressed_size}",
            data.len()
        ));
    }
    // A CRC of 0 means none was written (MCAP's specification).
    if crc != 0 && crc32fast::hash(&data) != crc {
        return Err("a chunk whose CRC does not match its contents".to_owned());
    }
    Ok(data)
}

impl Scan {
    /// Takes one record (top level, or inside a chunk at `offset`).
    fn record(&mut self, opcode: u8, body: &[u8]) -> Result<(), String> {
        let mut b = Body::new(body);
        match opcode {
            OP_SCHEMA => {
                let id = b.u16()?;
                let name = b.string()?;
                let _encoding = b.string()?;
                let n = b.u32()?;
                let data = b.take(u64::from(n))?.to_vec();
                self.schemas.insert(id, (name, data));
            }
            OP_CHANNEL => {
                let id = b.u16()?;
                let schema_id = b.u16()?;
                let topic = b.string()?;
                let _encoding = b.string()?;
                let metadata = b.map()?;
                self.channels.insert(id, Channel { schema_id, topic, metadata });
            }
            OP_MESSAGE => {
                let channel_id = b.u16()?;
                let _sequence = b.u32()?;
                let log_time = b.u64()?;
                let _publish_time = b.u64()?;
                let data = b.rest().to_vec();
                // Its channel may be defined later (the summary repeats the
                // channels of a chunk that was damaged): resolved at the end.
                self.messages.push(Message { channel_id, log_time, data });
            }
            OP_METADATA => {
                let name = b.string()?;
                let map = b.map()?;
                self.metadata.push((name, map));
            }
            _ => {}
        }
        Ok(())
    }

    /// Damage `what` at `at`, passed over to the next intact chunk: that
    /// chunk's offset, or `what` back if none follows.
    fn pass_over(&mut self, bytes: &[u8], at: usize, what: String) -> Result<usize, String> {
        let Some(next) = next_intact_chunk(bytes, at + 1) else { return Err(what) };
        self.damage.push(Damage {
            offset: at as u64,
            what: format!("{what}; read on from the next intact chunk, at offset {next}"),
        });
        Ok(next)
    }

    /// Drops the messages of channels no record defines, as one damage.
    fn resolve_orphans(&mut self) {
        let before = self.messages.len();
        let channels = &self.channels;
        self.messages.retain(|m| channels.contains_key(&m.channel_id));
        let orphans = before - self.messages.len();
        if orphans > 0 {
            self.damage.push(Damage {
                offset: 0,
                what: format!("{orphans} messages of channels that no channel record defines, left out"),
            });
        }
    }

    /// Takes a chunk at `offset`: its records, or damage.
    fn chunk(&mut self, offset: usize, body: &[u8]) {
        let data = match chunk_records(body) {
            Ok(d) => d,
            Err(what) => return self.damage.push(Damage { offset: offset as u64, what }),
        };
        let mut at = 0;
        while at < data.len() {
            match next_record(&data, at) {
                Ok((opcode, inner, end)) => {
                    if let Err(what) = self.record(opcode, inner) {
                        self.damage.push(Damage {
                            offset: offset as u64,
                            what: format!("in the chunk, at its byte {at}: {what}"),
                        });
                    }
                    at = end;
                }
                Err(what) => {
                    self.damage.push(Damage {
                        offset: offset as u64,
                        what: format!("in the chunk, at its byte {at}: {what}"),
                    });
                    return;
                }
            }
        }
    }
}

/// The next offset after `from` where an intact chunk starts (its framing
/// within the file and its CRC holding), if any.
fn next_intact_chunk(bytes: &[u8], from: usize) -> Option<usize> {
    (from..bytes.len().saturating_sub(9)).find(|&at| {
        bytes[at] == OP_CHUNK
            && next_record(bytes, at).is_ok_and(|(_, body, _)| {
                // A chunk's body holds its 4 headers first; a stray 0x06 rarely frames one.
                body.len() >= 36 && chunk_records(body).is_ok()
            })
    })
}

/// Scans a file's bytes; `Err` if it is not an MCAP file at all.
pub fn scan(bytes: &[u8]) -> Result<Scan, String> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err("not an MCAP file: it does not begin with MCAP's magic".to_owned());
    }
    let mut s = Scan::default();
    let mut at = MAGIC.len();
    while at < bytes.len() {
        if s.footer {
            if &bytes[at..] != MAGIC {
                s.damage.push(Damage {
                    offset: at as u64,
                    what: "the footer is not followed by MCAP's closing magic alone".into(),
                });
            }
            s.resolve_orphans();
            return Ok(s);
        }
        match next_record(bytes, at) {
            Ok((opcode, body, end)) => {
                // A record whose length was damaged frames, but its body
                // does not parse: what it swallowed is searched for a chunk.
                let framing = match opcode {
                    OP_CHUNK => {
                        s.chunk(at, body);
                        Ok(())
                    }
                    OP_FOOTER => {
                        s.footer = true;
                        Ok(())
                    }
                    OP_MESSAGE_INDEX => message_index(body),
                    0x00 | 0x10..=0x7f => Err(format!("a record of reserved opcode 0x{opcode:02x}")),
                    OP_DATA_END | 0x01 | 0x08..=0x0b | 0x0d | 0x0e | 0x80..=0xff => Ok(()),
                    _ => s.record(opcode, body),
                };
                match framing {
                    Ok(()) => at = end,
                    Err(what) => match s.pass_over(bytes, at, what) {
                        Ok(next) => at = next,
                        Err(what) => {
                            s.damage.push(Damage { offset: at as u64, what });
                            at = end;
                        }
                    },
                }
            }
            Err(what) => {
                // Past the last record that frames: a torn end if nothing
                // intact follows, else damage passed over.
                match s.pass_over(bytes, at, what) {
                    Ok(next) => at = next,
                    Err(_) => {
                        s.torn_at = Some(at as u64);
                        s.resolve_orphans();
                        return Ok(s);
                    }
                }
            }
        }
    }
    if s.footer {
        // The footer was the file's last record: the closing magic is missing.
        s.damage.push(Damage {
            offset: at as u64,
            what: "the file ends after its footer, without MCAP's closing magic".into(),
        });
    } else {
        s.torn_at = Some(at as u64);
    }
    s.resolve_orphans();
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![opcode];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn string(s: &str) -> Vec<u8> {
        [&(s.len() as u32).to_le_bytes()[..], s.as_bytes()].concat()
    }

    fn channel(id: u16) -> Vec<u8> {
        let body =
            [&id.to_le_bytes()[..], &0u16.to_le_bytes(), &string("/t"), &string("cdr"), &0u32.to_le_bytes()]
                .concat();
        record(OP_CHANNEL, &body)
    }

    fn message(channel: u16, t: u64, data: &[u8]) -> Vec<u8> {
        let body =
            [&channel.to_le_bytes()[..], &0u32.to_le_bytes(), &t.to_le_bytes(), &t.to_le_bytes(), data]
                .concat();
        record(OP_MESSAGE, &body)
    }

    fn chunk(records: &[u8]) -> Vec<u8> {
        let compressed = zstd::bulk::compress(records, 3).unwrap();
        let body = [
            &0u64.to_le_bytes()[..],
            &0u64.to_le_bytes(),
            &(records.len() as u64).to_le_bytes(),
            &crc32fast::hash(records).to_le_bytes(),
            &string("zstd"),
            &(compressed.len() as u64).to_le_bytes(),
            &compressed,
        ]
        .concat();
        record(OP_CHUNK, &body)
    }

    fn file(parts: &[Vec<u8>], complete: bool) -> Vec<u8> {
        let mut f = MAGIC.to_vec();
        for p in parts {
            f.extend_from_slice(p);
        }
        if complete {
            f.extend_from_slice(&record(OP_FOOTER, &[0; 20]));
            f.extend_from_slice(MAGIC);
        }
        f
    }

    #[test]
    fn a_complete_file_reads_whole() {
        let c1 = chunk(&[channel(1), message(1, 5, b"a")].concat());
        let c2 = chunk(&message(1, 6, b"b"));
        let s = scan(&file(&[c1, c2], true)).unwrap();
        assert!(s.complete(), "{s:?}");
        assert_eq!(s.messages.len(), 2);
    }

    #[test]
    fn the_magic_alone_is_a_torn_file_not_a_complete_one() {
        let s = scan(MAGIC).unwrap();
        assert!(!s.complete());
        assert_eq!(s.torn_at, Some(8));
        assert!(scan(b"not a bag").is_err());
    }

    #[test]
    fn a_flipped_byte_in_a_chunk_is_damage_and_the_chunks_after_it_are_read() {
        let c1 = chunk(&[channel(1), message(1, 5, b"first")].concat());
        let c2 = chunk(&message(1, 6, b"second"));
        let c3 = chunk(&message(1, 7, b"third"));
        let mut f = file(&[c1.clone(), c2.clone(), c3], true);
        // A byte of the second chunk's compressed records.
        let second_at = MAGIC.len() + c1.len();
        f[second_at + c2.len() - 3] ^= 0x40;
        let s = scan(&f).unwrap();
        assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
        assert_eq!(s.damage[0].offset, second_at as u64);
        let data: Vec<&[u8]> = s.messages.iter().map(|m| &m.data[..]).collect();
        assert_eq!(data, [&b"first"[..], b"third"]);
        assert!(!s.complete());
    }

    #[test]
    fn a_huge_record_length_is_passed_over_to_the_next_intact_chunk() {
        let c1 = chunk(&[channel(1), message(1, 5, b"first")].concat());
        let c2 = chunk(&message(1, 6, b"second"));
        let mut f = file(&[c1.clone(), c2], true);
        f[MAGIC.len() + 1..MAGIC.len() + 9].copy_from_slice(&u64::MAX.to_le_bytes());
        let s = scan(&f).unwrap();
        assert_eq!(s.damage[0].offset, 8, "{:?}", s.damage);
        // The channel was in the damaged chunk: the next one's message has none.
        assert!(s.messages.is_empty());
        assert!(
            s.damage.iter().any(|d| d.what.contains("1 messages of channels that no channel record")),
            "{:?}",
            s.damage
        );
    }

    #[test]
    fn an_inner_length_of_2_60_with_a_valid_crc_is_damage_not_an_allocation() {
        let mut inner = [channel(1), message(1, 5, b"x")].concat();
        let len_at = channel(1).len() + 1;
        inner[len_at..len_at + 8].copy_from_slice(&(1u64 << 60).to_le_bytes());
        let s = scan(&file(&[chunk(&inner)], true)).unwrap();
        assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
        assert!(s.damage[0].what.contains("1152921504606846976 bytes"), "{:?}", s.damage);
    }

    #[test]
    fn a_chunk_that_states_a_size_other_than_its_contents_is_damage() {
        let mut c = chunk(&[channel(1), message(1, 5, b"x")].concat());
        // uncompressed_size: after opcode, length, start and end times.
        c[9 + 16..9 + 24].copy_from_slice(&0u64.to_le_bytes());
        let s = scan(&file(&[c], true)).unwrap();
        assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
        assert!(s.messages.is_empty());
    }
}
