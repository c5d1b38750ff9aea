//! Typed publish / subscribe / query over one Zenoh session.

use crate::{mailbox, BusConfig, BusError, Keys};
use rummage_msgs::codec::{self, Message, JSON_ENCODING};
use rummage_msgs::CodecError;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

/// One reply of a batch query ([`Bus::query_batch`]).
#[derive(Debug)]
pub enum BatchItem<Rep> {
    /// The answer to the request at this position of the batch.
    Answer(usize, Result<Rep, BusError>),
    /// An error reply naming no request: it stands for every request of
    /// the batch not answered yet (a malformed batch, say).
    Failed(BusError),
}

/// The replies to one batch query, in the order they arrive.
pub struct BatchReplies<Rep> {
    replies: zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>,
    key: String,
    _m: PhantomData<fn() -> Rep>,
}

impl<Rep: Message> BatchReplies<Rep> {
    /// The key the batch was sent to.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The next reply; `None` once the query is finished (every reply
    /// in, or its timeout passed).
    pub async fn next(&self) -> Option<BatchItem<Rep>> {
        let reply = self.replies.recv_async().await.ok()?;
        let key = self.key.clone();
        Some(match reply.result() {
            Ok(sample) => {
                let Some(pos) = sample.attachment().and_then(|a| item_index(&a.to_bytes())) else {
                    return Some(BatchItem::Failed(BusError::Remote {
                        key,
                        message: "a batch reply without its request's position".into(),
                    }));
                };
                let rep = codec::decode(&sample.payload().to_bytes())
                    .map_err(|source| BusError::Codec { key, source });
                BatchItem::Answer(pos, rep)
            }
            Err(err) => BatchItem::Failed(BusError::Remote {
                key,
                message: String::from_utf8_lossy(&err.payload().to_bytes()).into_owned(),
            }),
        })
    }
}

/// The position a batch reply's attachment names (a little-endian u32).
fn item_index(bytes: &[u8]) -> Option<usize> {
    let b: [u8; 4] = bytes.try_into().ok()?;
    Some(u32::from_le_bytes(b) as usize)
}

/// An open client session bound to one work cell.
#[derive(Clone)]
pub struct Bus {
    session: zenoh::Session,
    keys: Keys,
    malformed: Arc<AtomicU64>,
    overflowed: Arc<AtomicU64>,
}

/// Messages a subscriber queues before it drops its oldest
/// ([`Bus::subscribe`]; Zenoh's own default FIFO is as long, but blocks).
pub const DEFAULT_QUEUE: usize = 256;

fn binary_encoding<M: Message>() -> Encoding {
    Encoding::APPLICATION_OCTET_STREAM.with_schema(M::SCHEMA)
}

impl Bus {
    /// Opens a client session (client mode, multicast scouting off).
    pub async fn open(cfg: &BusConfig) -> Result<Bus, BusError> {
        let keys = Keys::new(&cfg.cell)?;
        let session = zenoh::open(cfg.client_config()?).await?;
        // Zenoh's transport messages name sessions by id only.
        tracing::debug!(zid = %session.zid(), cell = %cfg.cell, "zenoh session open");
        Ok(Bus {
            session,
            keys,
            malformed: Arc::new(AtomicU64::new(0)),
            overflowed: Arc::new(AtomicU64::new(0)),
        })
    }

    /// A bus over an already open session (the router's own: see
    /// [`crate::Router::bus`]).
    pub(crate) fn on_session(session: zenoh::Session, cell: &str) -> Result<Bus, BusError> {
        Ok(Bus {
            session,
            keys: Keys::new(cell)?,
            malformed: Arc::new(AtomicU64::new(0)),
            overflowed: Arc::new(AtomicU64::new(0)),
        })
    }

    /// The cell's keys.
    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    /// The underlying Zenoh session (for liveliness and anything not wrapped here).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Malformed messages received so far (decoded with an error, then dropped).
    pub fn malformed(&self) -> u64 {
        self.malformed.load(Ordering::Relaxed)
    }

    /// Messages dropped so far because a subscriber's queue was full.
    pub fn overflowed(&self) -> u64 {
        self.overflowed.load(Ordering::Relaxed)
    }

    fn count_malformed(&self, key: &str, e: &dyn std::fmt::Display) {
        let n = self.malformed.fetch_add(1, Ordering::Relaxed) + 1;
        tracing::warn!(key, error = %e, malformed_total = n, "dropping malformed message");
    }

    /// Publishes a binary message. Congestion blocks instead of dropping
    /// (Zenoh's default for puts drops under congestion, and a dropped
    /// camera frame or map stalls whoever waits for it).
    pub async fn put<M: Message>(&self, key: &str, msg: &M) -> Result<(), BusError> {
        let bytes = codec::encode(msg).map_err(|source| BusError::Codec {
            key: key.into(),
            source,
        })?;
        self.session
            .put(key, bytes)
            .encoding(binary_encoding::<M>())
            .congestion_control(CongestionControl::Block)
            .await?;
        Ok(())
    }

    /// Publishes a JSON payload.
    pub async fn put_json<T: Serialize>(&self, key: &str, value: &T) -> Result<(), BusError> {
        self.session
            .put(key, codec::to_json(value))
            .encoding(Encoding::APPLICATION_JSON)
            .congestion_control(CongestionControl::Block)
            .await?;
        Ok(())
    }

    /// Publishes raw bytes (tests, bridges).
    pub async fn put_raw(&self, key: &str, bytes: Vec<u8>) -> Result<(), BusError> {
        self.session.put(key, bytes).await?;
        Ok(())
    }

    /// Subscribes to binary messages of type `M` on `key` (may contain wildcards).
    pub async fn subscribe<M: Message>(&self, key: &str) -> Result<Subscriber<M>, BusError> {
        self.subscribe_with(key, DEFAULT_QUEUE).await
    }

    /// Subscribes with a queue of `capacity` messages: when the reader
    /// falls behind, the oldest queued message is dropped and counted
    /// ([`Bus::overflowed`]), so a slow reader never blocks the session
    /// (latest-value semantics; a capacity of 1 keeps only the newest).
    pub async fn subscribe_with<M: Message>(
        &self,
        key: &str,
        capacity: usize,
    ) -> Result<Subscriber<M>, BusError> {
        let (inner, queue) = self.declare_mailbox(key, capacity).await?;
        Ok(Subscriber {
            _inner: inner,
            queue,
            bus: self.clone(),
            _m: PhantomData,
        })
    }

    /// Subscribes to raw samples (payloads of foreign formats, such as
    /// ROS 2's CDR) with the same non-blocking queue as
    /// [`Bus::subscribe_with`].
    pub async fn subscribe_raw(
        &self,
        key: &str,
        capacity: usize,
    ) -> Result<RawSubscriber, BusError> {
        let (inner, queue) = self.declare_mailbox(key, capacity).await?;
        Ok(RawSubscriber {
            _inner: inner,
            queue,
        })
    }

    async fn declare_mailbox(
        &self,
        key: &str,
        capacity: usize,
    ) -> Result<(zenoh::pubsub::Subscriber<()>, mailbox::Mailbox<Sample>), BusError> {
        let total = self.overflowed.clone();
        let k = key.to_string();
        let (tx, rx) = mailbox::mailbox(capacity, move |n| {
            let all = total.fetch_add(1, Ordering::Relaxed) + 1;
            // Once, then every 100th: a reader behind drops many in a row.
            if n == 1 || n % 100 == 0 {
                tracing::warn!(key = %k, dropped = n, dropped_total = all,
                    "subscriber behind: dropping its oldest queued message");
            }
        });
        let inner = self
            .session
            .declare_subscriber(key.to_string())
            .callback(move |sample| tx.push(sample))
            .await?;
        Ok((inner, rx))
    }

    /// Sends a binary query and decodes the first reply.
    pub async fn query<Req: Message, Rep: Message>(
        &self,
        key: &str,
        req: &Req,
        timeout: Duration,
    ) -> Result<Rep, BusError> {
        let bytes = codec::encode(req).map_err(|source| BusError::Codec {
            key: key.into(),
            source,
        })?;
        let reply = self
            .query_bytes(key, Some((bytes, binary_encoding::<Req>())), timeout)
            .await?;
        codec::decode(&reply).map_err(|source| BusError::Codec {
            key: key.into(),
            source,
        })
    }

    /// Sends a query with no payload and decodes the first reply as JSON.
    pub async fn query_json<T: DeserializeOwned>(
        &self,
        selector: &str,
        timeout: Duration,
    ) -> Result<T, BusError> {
        let reply = self.query_bytes(selector, None, timeout).await?;
        codec::from_json(&reply).map_err(|e| BusError::Remote {
            key: selector.into(),
            message: e.to_string(),
        })
    }

    /// Sends a query with a JSON payload and decodes the first reply as JSON.
    pub async fn query_json_with<T: DeserializeOwned>(
        &self,
        selector: &str,
        body: Vec<u8>,
        timeout: Duration,
    ) -> Result<T, BusError> {
        let reply = self
            .query_bytes(selector, Some((body, Encoding::APPLICATION_JSON)), timeout)
            .await?;
        codec::from_json(&reply).map_err(|e| BusError::Remote {
            key: selector.into(),
            message: e.to_string(),
        })
    }

    /// Sends a query with no payload and decodes the first reply as a binary message.
    pub async fn query_empty<Rep: Message>(
        &self,
        selector: &str,
        timeout: Duration,
    ) -> Result<Rep, BusError> {
        let reply = self.query_bytes(selector, None, timeout).await?;
        codec::decode(&reply).map_err(|source| BusError::Codec {
            key: selector.into(),
            source,
        })
    }

    /// Sends a query and returns the first reply's bytes.
    pub async fn query_bytes(
        &self,
        selector: &str,
        payload: Option<(Vec<u8>, Encoding)>,
        timeout: Duration,
    ) -> Result<Vec<u8>, BusError> {
        let mut get = self.session.get(selector.to_string()).timeout(timeout);
        if let Some((bytes, enc)) = payload {
            get = get.payload(bytes).encoding(enc);
        }
        let replies = get.await?;
        match replies.recv_async().await {
            Ok(reply) => match reply.result() {
                Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                Err(err) => Err(BusError::Remote {
                    key: selector.into(),
                    message: String::from_utf8_lossy(&err.payload().to_bytes()).into_owned(),
                }),
            },
            Err(_) => Err(BusError::Timeout {
                key: selector.into(),
                timeout_ms: timeout.as_millis() as u64,
            }),
        }
    }

    /// Sends one query carrying several requests (see [`Incoming::decode_batch`])
    /// and returns its replies as they come, each naming the request it
    /// answers ([`Incoming::reply_item`]). `timeout` bounds the whole query.
    pub async fn query_batch<Req: Message, Rep: Message>(
        &self,
        key: &str,
        reqs: &[&Req],
        timeout: Duration,
    ) -> Result<BatchReplies<Rep>, BusError> {
        let bytes = codec::encode_all(reqs).map_err(|source| BusError::Codec {
            key: key.into(),
            source,
        })?;
        let replies = self
            .session
            .get(key.to_string())
            .payload(bytes)
            .encoding(binary_encoding::<Req>())
            // Every reply as it comes (the default holds them to the end).
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(timeout)
            .await?;
        Ok(BatchReplies {
            replies,
            key: key.to_string(),
            _m: PhantomData,
        })
    }

    /// Declares a queryable on `key`; receive queries with [`Queryable::recv`].
    pub async fn queryable(&self, key: &str) -> Result<Queryable, BusError> {
        let inner = self.session.declare_queryable(key.to_string()).await?;
        Ok(Queryable {
            inner,
            bus: self.clone(),
        })
    }

    /// Closes the session (for a bus on a router's session
    /// ([`crate::Router::bus`]), that stops the router).
    pub async fn close(self) -> Result<(), BusError> {
        self.session.close().await?;
        Ok(())
    }
}

/// A typed subscriber: malformed messages are counted, logged and skipped.
pub struct Subscriber<M> {
    /// Kept for its lifetime: dropping it undeclares the subscription.
    _inner: zenoh::pubsub::Subscriber<()>,
    queue: mailbox::Mailbox<Sample>,
    bus: Bus,
    _m: PhantomData<M>,
}

impl<M: Message> Subscriber<M> {
    /// The next well-formed message and its key; `None` when the session closed.
    pub async fn recv(&self) -> Option<(M, String)> {
        loop {
            let sample = self.queue.recv().await?;
            let key = sample.key_expr().as_str().to_string();
            match codec::decode::<M>(&sample.payload().to_bytes()) {
                Ok(m) => return Some((m, key)),
                Err(e) => self.bus.count_malformed(&key, &e),
            }
        }
    }

    /// Like [`Subscriber::recv`] but keeps only the newest message already queued.
    pub async fn recv_latest(&self) -> Option<(M, String)> {
        let mut latest = self.recv().await?;
        while let Some(sample) = self.queue.try_recv() {
            let key = sample.key_expr().as_str().to_string();
            match codec::decode::<M>(&sample.payload().to_bytes()) {
                Ok(m) => latest = (m, key),
                Err(e) => self.bus.count_malformed(&key, &e),
            }
        }
        Some(latest)
    }

    /// Messages this subscriber dropped because its queue was full.
    pub fn dropped(&self) -> u64 {
        self.queue.dropped()
    }
}

/// A raw subscriber ([`Bus::subscribe_raw`]).
pub struct RawSubscriber {
    /// Kept for its lifetime: dropping it undeclares the subscription.
    _inner: zenoh::pubsub::Subscriber<()>,
    queue: mailbox::Mailbox<Sample>,
}

impl RawSubscriber {
    /// The next sample's payload and key; `None` when the session closed.
    pub async fn recv(&self) -> Option<(Vec<u8>, String)> {
        let sample = self.queue.recv().await?;
        Some((
            sample.payload().to_bytes().into_owned(),
            sample.key_expr().as_str().to_string(),
        ))
    }

    /// Samples dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.queue.dropped()
    }
}

/// A declared queryable.
pub struct Queryable {
    inner: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    bus: Bus,
}

impl Queryable {
    /// The next query; `None` when the session closed.
    pub async fn recv(&self) -> Option<Incoming> {
        let query = self.inner.recv_async().await.ok()?;
        Some(Incoming {
            query,
            bus: self.bus.clone(),
        })
    }
}

/// One received query.
pub struct Incoming {
    query: zenoh::query::Query,
    bus: Bus,
}

impl Incoming {
    /// The key the query was addressed to.
    pub fn key(&self) -> String {
        self.query.key_expr().as_str().to_string()
    }

    /// A selector parameter (`key?name=value`).
    pub fn param(&self, name: &str) -> Option<String> {
        self.query.parameters().get(name).map(str::to_string)
    }

    /// Decodes the query's payload; a malformed one is counted and logged.
    pub fn decode<M: Message>(&self) -> Result<M, CodecError> {
        let bytes = self.payload_bytes();
        codec::decode::<M>(&bytes).inspect_err(|e| self.bus.count_malformed(&self.key(), e))
    }

    /// Decodes a payload of one or more requests ([`Bus::query_batch`];
    /// a plain [`Bus::query`] carries one); a malformed one is counted
    /// and logged.
    pub fn decode_batch<M: Message>(&self) -> Result<Vec<M>, CodecError> {
        let bytes = self.payload_bytes();
        codec::decode_all::<M>(&bytes).inspect_err(|e| self.bus.count_malformed(&self.key(), e))
    }

    /// Decodes a JSON payload.
    pub fn decode_json<T: DeserializeOwned>(&self) -> Result<T, codec::JsonError> {
        let bytes = self.payload_bytes();
        codec::from_json(&bytes).inspect_err(|e| self.bus.count_malformed(&self.key(), e))
    }

    /// The query's payload (empty when it has none).
    fn payload_bytes(&self) -> Vec<u8> {
        self.query
            .payload()
            .map(|p| p.to_bytes().into_owned())
            .unwrap_or_default()
    }

    /// True when the query carries a payload.
    pub fn has_payload(&self) -> bool {
        self.query.payload().is_some_and(|p| !p.is_empty())
    }

    /// True when the payload's encoding says JSON.
    pub fn is_json(&self) -> bool {
        self.query
            .encoding()
            .is_some_and(|e| e.to_string().starts_with(JSON_ENCODING))
    }

    /// Replies with a binary message.
    pub async fn reply<M: Message>(&self, msg: &M) -> Result<(), BusError> {
        self.binary_reply(msg)?.await?;
        Ok(())
    }

    /// Replies to the request at position `index` of a batch
    /// ([`Incoming::decode_batch`]); the position travels in the reply's
    /// attachment, and [`Bus::query`] reads the first reply as usual.
    pub async fn reply_item<M: Message>(&self, index: usize, msg: &M) -> Result<(), BusError> {
        let index = u32::try_from(index).map_err(|_| BusError::Codec {
            key: self.key(),
            source: CodecError::TooLarge { len: index },
        })?;
        self.binary_reply(msg)?
            .attachment(index.to_le_bytes().to_vec())
            .await?;
        Ok(())
    }

    /// A reply carrying `msg` in the binary codec, ready to send.
    fn binary_reply<M: Message>(
        &self,
        msg: &M,
    ) -> Result<zenoh::query::ReplyBuilder<'_, '_, zenoh::query::ReplyBuilderPut>, BusError> {
        let bytes = codec::encode(msg).map_err(|source| BusError::Codec {
            key: self.key(),
            source,
        })?;
        Ok(self
            .query
            .reply(self.query.key_expr().clone(), bytes)
            .encoding(binary_encoding::<M>()))
    }

    /// Replies with JSON.
    pub async fn reply_json<T: Serialize>(&self, value: &T) -> Result<(), BusError> {
        self.query
            .reply(self.query.key_expr().clone(), codec::to_json(value))
            .encoding(Encoding::APPLICATION_JSON)
            .await?;
        Ok(())
    }

    /// Replies with text of the given media type.
    pub async fn reply_text(&self, media_type: &str, text: String) -> Result<(), BusError> {
        self.query
            .reply(self.query.key_expr().clone(), text)
            .encoding(Encoding::from(media_type.to_string()))
            .await?;
        Ok(())
    }

    /// Replies with an error message.
    pub async fn reply_err(&self, message: &str) -> Result<(), BusError> {
        self.query.reply_err(message.to_string()).await?;
        Ok(())
    }
}
