//! perpetua: entry points for the fuzz targets of perpetua's `fuzz/`.
//!
//! [`decode_rtps_message`] decodes one datagram as the receive path does.
//! [`Receiver`] goes further: it is the receive path itself, the
//! participant's `MessageReceiver` with readers and a writer matched with one
//! remote participant, so that a datagram's submessages reach the code that
//! acts on them (writer proxies, fragment reassembly, ACKNACK and NACK_FRAG
//! handling, repairs) rather than stopping at an unknown entity. Nothing it
//! does reaches the network: its sender discards every datagram, since a
//! fuzzed INFO_REPLY could name any address.

use std::{
  cell::RefCell,
  rc::Rc,
  sync::{Arc, Mutex, RwLock},
  time::Duration as StdDuration,
};

use bytes::Bytes;

use crate::{
  dds::{
    ddsdata::DDSData,
    qos::{
      policy::{Durability, History, Reliability},
      QosPolicyBuilder,
    },
    statusevents::{
      sync_status_channel, DataReaderStatus, DataWriterStatus, DomainParticipantStatusEvent,
      StatusChannelReceiver,
    },
    typedesc::TypeDesc,
    with_key::{datawriter::WriteOptions, simpledatareader::ReaderCommand},
  },
  discovery::discovery::Discovery,
  messages::submessages::{
    elements::serialized_payload::SerializedPayload, submessages::AckSubmessage,
  },
  mio_source,
  network::{udp_listener::PacketOrigin, udp_sender::UDPSender, util::IfAddr},
  polling::{new_shared_timer, wake_channel, LoopWaker, SharedTimer, WakeReceiver},
  rtps::{
    constant::DEFAULT_WRITER_MAX_SAMPLES,
    fragment_assembler::ReassemblyLimits,
    message_receiver::MessageReceiver,
    reader::{Reader, ReaderIngredients},
    rtps_reader_proxy::RtpsReaderProxy,
    timed_event::DpTimerEvent,
    transmit::InterfaceObservations,
    writer::{Writer, WriterIngredients},
    writer_send_buffer::WriterSendBuffer,
  },
  structure::{
    dds_cache::DDSCache,
    entity::RTPSEntity,
    duration::Duration,
    guid::{EntityId, EntityKind, GuidPrefix, GUID},
  },
  RepresentationIdentifier,
};

/// One datagram decoded as the receive path decodes each one: whether it
/// decodes.
pub fn decode_rtps_message(datagram: &[u8]) -> bool {
  crate::rtps::Message::read_from_buffer(&Bytes::copy_from_slice(datagram)).is_ok()
}

/// The participant the [`Receiver`] is.
pub const OWN_PREFIX: [u8; 12] = *b"perpetua-own";
/// The one remote participant the [`Receiver`]'s endpoints are matched with.
pub const REMOTE_PREFIX: [u8; 12] = *b"perpetua-rem";
/// Entity ids (key, kind) of the receiver's endpoints and of the remote
/// endpoints matched with them: a reliable keyed reader, a best-effort
/// keyless reader, a reliable writer, plus the built-in SEDP publications
/// and SPDP readers.
pub const RELIABLE_READER: [u8; 4] = [0, 0, 1, 0x07];
pub const REMOTE_RELIABLE_WRITER: [u8; 4] = [0, 0, 1, 0x02];
pub const BEST_EFFORT_READER: [u8; 4] = [0, 0, 2, 0x04];
pub const REMOTE_BEST_EFFORT_WRITER: [u8; 4] = [0, 0, 2, 0x03];
pub const RELIABLE_WRITER: [u8; 4] = [0, 0, 3, 0x02];
pub const REMOTE_RELIABLE_READER: [u8; 4] = [0, 0, 3, 0x07];

/// The largest user sample the receiver reassembles, as perpetua's nodes set
/// it (`DomainParticipantBuilder::max_sample_size`).
const MAX_SAMPLE_SIZE: usize = 4 * 1024 * 1024;
/// The samples the writer holds: small ones and one sent in fragments, so
/// that ACKNACK and NACK_FRAG have something to repair.
const WRITER_SAMPLES: [usize; 4] = [16, 200, 4000, 64];

fn entity(id: [u8; 4]) -> EntityId {
  EntityId::new([id[0], id[1], id[2]], EntityKind::from(id[3]))
}

/// RustDDS's receive path with one remote participant matched, driven one
/// datagram at a time; timers fire when asked, not by the clock.
pub struct Receiver {
  message_receiver: MessageReceiver,
  writer: Writer,
  timer: SharedTimer<DpTimerEvent>,
  acknack_receiver: WakeReceiver<(GuidPrefix, AckSubmessage, bool)>,
  // Ends of channels the endpoints report to; kept so that sends do not fail.
  _spdp_liveness: WakeReceiver<GuidPrefix>,
  _reader_status: Vec<StatusChannelReceiver<DataReaderStatus>>,
  _writer_status: StatusChannelReceiver<DataWriterStatus>,
  _participant_status: StatusChannelReceiver<DomainParticipantStatusEvent>,
  _reader_ends: Vec<Box<dyn std::any::Any>>,
}

impl Receiver {
  pub fn new() -> Self {
    let own = GuidPrefix::new(&OWN_PREFIX);
    let remote = GuidPrefix::new(&REMOTE_PREFIX);
    let sender = Rc::new(UDPSender::sending_nothing().expect("a socket on 127.0.0.1"));
    let timer = new_shared_timer();
    let waker = LoopWaker::new();
    let (acknack_sender, acknack_receiver) = wake_channel(1024, &waker);
    let (spdp_liveness_sender, spdp_liveness) = wake_channel(1024, &waker);
    let mut message_receiver = MessageReceiver::new(
      own,
      acknack_sender,
      spdp_liveness_sender,
      None,
      Rc::new(RefCell::new(InterfaceObservations::new())),
    );
    let (participant_status_sender, participant_status) = sync_status_channel(16).unwrap();
    let dds_cache = Arc::new(RwLock::new(DDSCache::new()));
    let user_limits = Rc::new(ReassemblyLimits::new(MAX_SAMPLE_SIZE));
    let built_in_limits = Rc::new(ReassemblyLimits::new(
      ReassemblyLimits::BUILT_IN_MAX_SAMPLE_SIZE,
    ));

    let reliable = QosPolicyBuilder::new()
      .reliability(Reliability::Reliable {
        max_blocking_time: Duration::from_millis(100),
      })
      .history(History::KeepLast { depth: 8 })
      .durability(Durability::TransientLocal)
      .build();
    let best_effort = QosPolicyBuilder::new()
      .reliability(Reliability::BestEffort)
      .history(History::KeepLast { depth: 8 })
      .build();

    let mut reader_status = Vec::new();
    let mut reader_ends: Vec<Box<dyn std::any::Any>> = Vec::new();
    let readers = [
      (entity(RELIABLE_READER), "reliable", reliable.clone(), false),
      (entity(BEST_EFFORT_READER), "best_effort", best_effort.clone(), false),
      (
        EntityId::SEDP_BUILTIN_PUBLICATIONS_READER,
        "DCPSPublication",
        Discovery::builtin_subscriber_qos(),
        false,
      ),
      (
        EntityId::SPDP_BUILTIN_PARTICIPANT_READER,
        "DCPSParticipant",
        Discovery::create_spdp_participant_qos(),
        true,
      ),
    ];
    for (entity_id, topic_name, qos_policy, like_stateless) in readers {
      let topic_cache_handle = dds_cache.write().unwrap().add_new_topic(
        topic_name.to_string(),
        TypeDesc::new(topic_name.to_string()),
        &qos_policy,
      );
      let (notification_sender, notification_receiver) = mio_source::notification_channel(1024);
      let (poll_event_source, poll_event_sender) = mio_source::make_poll_channel().unwrap();
      let (status_sender, status_receiver) = sync_status_channel(16).unwrap();
      let (command_sender, data_reader_command_receiver) =
        wake_channel::<ReaderCommand>(16, &waker);
      let is_user_defined = entity_id.entity_kind.is_user_defined();
      let mut reader = Reader::new(
        ReaderIngredients {
          guid: GUID::new(own, entity_id),
          notification_sender,
          status_sender,
          topic_name: topic_name.to_string(),
          topic_cache_handle,
          like_stateless,
          qos_policy: qos_policy.clone(),
          data_reader_command_receiver,
          data_reader_waker: Arc::new(Mutex::new(None)),
          poll_event_sender,
          discovery_notify: None,
          security_plugins: None,
        },
        Rc::clone(&sender),
        Rc::clone(&timer),
        participant_status_sender.clone(),
      );
      reader.set_reassembly_limits(Rc::clone(if is_user_defined {
        &user_limits
      } else {
        &built_in_limits
      }));
      let remote_writer = match entity_id {
        EntityId::SEDP_BUILTIN_PUBLICATIONS_READER => {
          Some(EntityId::SEDP_BUILTIN_PUBLICATIONS_WRITER)
        }
        EntityId::SPDP_BUILTIN_PARTICIPANT_READER => None, // takes from anyone
        _ if entity_id == entity(RELIABLE_READER) => Some(entity(REMOTE_RELIABLE_WRITER)),
        _ => Some(entity(REMOTE_BEST_EFFORT_WRITER)),
      };
      if let Some(writer_id) = remote_writer {
        reader.matched_writer_add(
          GUID::new(remote, writer_id),
          EntityId::UNKNOWN,
          vec![],
          vec![],
          &qos_policy,
        );
      }
      message_receiver.add_reader(reader);
      reader_status.push(status_receiver);
      reader_ends.push(Box::new(notification_receiver));
      reader_ends.push(Box::new(poll_event_source));
      reader_ends.push(Box::new(command_sender));
    }

    let writer_guid = GUID::new(own, entity(RELIABLE_WRITER));
    let send_buffer = WriterSendBuffer::new(
      writer_guid,
      "reliable_out".to_string(),
      true,
      false,
      false,
      DEFAULT_WRITER_MAX_SAMPLES,
      DEFAULT_WRITER_MAX_SAMPLES,
      DEFAULT_WRITER_MAX_SAMPLES,
    );
    for len in WRITER_SAMPLES {
      let data = DDSData::new(SerializedPayload::new(
        RepresentationIdentifier::CDR_LE,
        vec![0x5a; len],
      ));
      // Room for every sample: the buffer's limits are far above four.
      let _ = send_buffer.admit_blocking(WriteOptions::default(), data, Some(StdDuration::ZERO));
    }
    let (writer_status_sender, writer_status) = sync_status_channel(16).unwrap();
    let mut writer = Writer::new(
      WriterIngredients {
        guid: writer_guid,
        send_buffer,
        topic_name: "reliable_out".to_string(),
        like_stateless: false,
        qos_policies: reliable.clone(),
        status_sender: writer_status_sender,
        security_plugins: None,
      },
      Rc::clone(&sender),
      Rc::clone(&timer),
      participant_status_sender,
      Rc::new(RefCell::new(InterfaceObservations::default())),
      Rc::from(Vec::<IfAddr>::new()),
    );
    let remote_reader = RtpsReaderProxy::new(
      GUID::new(remote, entity(REMOTE_RELIABLE_READER)),
      reliable.clone(),
      false,
    );
    writer.update_reader_proxy(&remote_reader, &reliable);
    writer.process_pending();

    Self {
      message_receiver,
      writer,
      timer,
      acknack_receiver,
      _spdp_liveness: spdp_liveness,
      _reader_status: reader_status,
      _writer_status: writer_status,
      _participant_status: participant_status,
      _reader_ends: reader_ends,
    }
  }

  /// One datagram through the receive path, as the participant's event loop
  /// takes it: the message receiver hands submessages to the readers, and
  /// the ACKNACKs and NACK_FRAGs it passes on reach the writer.
  pub fn handle_datagram(&mut self, datagram: &[u8]) {
    self
      .message_receiver
      .handle_received_packet(&Bytes::copy_from_slice(datagram), PacketOrigin::UNKNOWN);
    while let Ok((prefix, ack, final_flag)) = self.acknack_receiver.try_recv() {
      if ack.writer_id() == self.writer.guid().entity_id {
        self.writer.handle_ack_nack(prefix, &ack, final_flag);
      }
    }
  }

  /// Every timed event scheduled so far, fired now whatever its deadline
  /// (repairs, heartbeats, reader timeouts), as the event loop would fire
  /// them once due. Events they schedule wait for the next call.
  pub fn fire_timers(&mut self) {
    let due = self.timer.borrow_mut().take_all();
    for event in due {
      match event {
        DpTimerEvent::Reader { entity_id, event } => {
          if let Some(reader) = self.message_receiver.reader_mut(entity_id) {
            reader.handle_timed_event(event);
          }
        }
        DpTimerEvent::Writer { entity_id, event } => {
          if entity_id == self.writer.guid().entity_id {
            self.writer.handle_timed_event(event);
          }
        }
        DpTimerEvent::PreemptiveAcknack => self.message_receiver.send_preemptive_acknacks(),
        DpTimerEvent::CacheGc => {}
      }
    }
  }

  /// The bytes of a datagram with a valid RTPS header from the remote
  /// participant, followed by `submessages`.
  pub fn from_remote(submessages: &[u8]) -> Vec<u8> {
    let mut datagram = Vec::with_capacity(20 + submessages.len());
    datagram.extend_from_slice(b"RTPS\x02\x04\x01\x0f");
    datagram.extend_from_slice(&REMOTE_PREFIX);
    datagram.extend_from_slice(submessages);
    datagram
  }

  /// A fuzz input: records, each a flag byte, a 16-bit little-endian length
  /// and that many bytes (the last record takes what is left). With the
  /// flag's low bit set, the bytes are submessages and come from the remote
  /// participant ([`Receiver::from_remote`]); otherwise they are the whole
  /// datagram. With bit 1 set, the timers fire after the datagram.
  pub fn run(input: &[u8]) {
    let mut receiver = Self::new();
    let mut rest = input;
    while let [flags, rest_after_flags @ ..] = rest {
      let (len, body) = match rest_after_flags {
        [lo, hi, body @ ..] => (usize::from(u16::from_le_bytes([*lo, *hi])), body),
        _ => (rest_after_flags.len(), rest_after_flags),
      };
      let (record, after) = body.split_at(len.min(body.len()));
      if flags & 1 == 1 {
        receiver.handle_datagram(&Self::from_remote(record));
      } else {
        receiver.handle_datagram(record);
      }
      if flags & 2 == 2 {
        receiver.fire_timers();
      }
      rest = after;
    }
  }
}

impl Default for Receiver {
  fn default() -> Self {
    Self::new()
  }
}

#[cfg(test)]
mod tests {
  use super::*;
  use crate::structure::sequence_number::SequenceNumber;

  // A DATA submessage, little-endian, from `writer` to `reader`, with
  // sequence number `sn` and a CDR_LE payload.
  fn data(reader: [u8; 4], writer: [u8; 4], sn: u32, payload: &[u8]) -> Vec<u8> {
    let mut body = vec![0, 0, 16, 0]; // extraFlags, octetsToInlineQos
    body.extend_from_slice(&reader);
    body.extend_from_slice(&writer);
    body.extend_from_slice(&0i32.to_le_bytes());
    body.extend_from_slice(&sn.to_le_bytes());
    body.extend_from_slice(&[0x00, 0x01, 0, 0]); // CDR_LE
    body.extend_from_slice(payload);
    let mut submessage = vec![0x15, 0x05]; // DATA, little-endian | data present
    submessage.extend_from_slice(&(body.len() as u16).to_le_bytes());
    submessage.extend_from_slice(&body);
    submessage
  }

  // The harness reaches the readers: a DATA from the matched remote writer
  // lands in the reliable reader's history, one from an unmatched writer
  // does not.
  #[test]
  fn data_from_the_matched_writer_reaches_the_reader() {
    let mut receiver = Receiver::new();
    let reader = entity(RELIABLE_READER);
    let unmatched = [0, 0, 9, 0x02];
    receiver.handle_datagram(&Receiver::from_remote(&data(
      RELIABLE_READER,
      unmatched,
      1,
      &[1, 2, 3, 4],
    )));
    assert!(receiver
      .message_receiver
      .reader_mut(reader)
      .unwrap()
      .history_cache_sequence_start_and_end_numbers()
      .is_empty());
    receiver.handle_datagram(&Receiver::from_remote(&data(
      RELIABLE_READER,
      REMOTE_RELIABLE_WRITER,
      1,
      &[1, 2, 3, 4],
    )));
    assert_eq!(
      receiver
        .message_receiver
        .reader_mut(reader)
        .unwrap()
        .history_cache_sequence_start_and_end_numbers(),
      vec![SequenceNumber::new(1), SequenceNumber::new(1)]
    );
  }

  // The harness reaches the writer: an ACKNACK from the matched remote
  // reader acknowledging samples 1 to 4 moves the writer's acknowledged
  // frontier past them.
  #[test]
  fn acknack_from_the_matched_reader_reaches_the_writer() {
    let mut receiver = Receiver::new();
    let remote_reader = GUID::new(
      GuidPrefix::new(&REMOTE_PREFIX),
      entity(REMOTE_RELIABLE_READER),
    );
    let acked_before = |r: &Receiver| {
      r.writer
        .reader_proxy(&remote_reader)
        .unwrap()
        .acked_up_to_before()
    };
    assert!(acked_before(&receiver) < SequenceNumber::new(5));
    // ACKNACK: readerSNState base 5, no bits (all of 1..=4 received).
    let mut body = Vec::new();
    body.extend_from_slice(&REMOTE_RELIABLE_READER);
    body.extend_from_slice(&RELIABLE_WRITER);
    body.extend_from_slice(&0i32.to_le_bytes());
    body.extend_from_slice(&5u32.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes()); // numBits
    body.extend_from_slice(&1i32.to_le_bytes()); // count
    let mut submessage = vec![0x06, 0x03];
    submessage.extend_from_slice(&(body.len() as u16).to_le_bytes());
    submessage.extend_from_slice(&body);
    receiver.handle_datagram(&Receiver::from_remote(&submessage));
    assert_eq!(acked_before(&receiver), SequenceNumber::new(5));
  }

  // A record of the fuzz input format reaches the receiver as a datagram.
  #[test]
  fn run_reads_records() {
    let submessage = data(RELIABLE_READER, REMOTE_RELIABLE_WRITER, 1, &[7; 8]);
    let mut input = vec![3];
    input.extend_from_slice(&(submessage.len() as u16).to_le_bytes());
    input.extend_from_slice(&submessage);
    input.extend_from_slice(&[0, 3, 0, b'R', b'T']); // a short datagram
    Receiver::run(&input);
    Receiver::run(&[]);
    Receiver::run(&[1]);
  }
}
