//! The dongle links: their state as the API shows it, which link reaches each blimp (the one
//! whose dongle is on the blimp's roster channel), what that link can do, and where each
//! outbound message goes.

use super::*;

#[derive(Debug, Clone, Default)]
pub(super) struct LinkView {
    pub(super) name: String,
    pub(super) state: api::LinkState,
    pub(super) error: Option<String>,
    pub(super) hello: Option<Hello>,
    pub(super) connects: u32,
    pub(super) queue_drops: u64,
    pub(super) caps: Capabilities,
    /// Dropped frames that are no blimp's own figures (see [`api::LinkStatus::rejects`]).
    pub(super) rejects: api::RejectCounts,
    pub(super) rejects_by_id: BTreeMap<u8, api::RejectCounts>,
    /// Its dongle reports the send status of each frame.
    pub(super) send_statuses: bool,
}

impl SwarmState {
    /// Declare a link (before its driver runs); returns its index. With several links, each
    /// blimp is reached through the link whose dongle is on its roster channel.
    pub fn add_link(&mut self, name: String, caps: Capabilities) -> usize {
        if self.links.is_empty() {
            self.caps = caps;
        }
        self.links.push(LinkView {
            name,
            state: api::LinkState::Connecting,
            caps,
            ..Default::default()
        });
        self.links.len() - 1
    }

    /// The link blimp `i` is reached through: the only link; else the link whose dongle is
    /// on the blimp's roster channel (an up one first); else the link it was last heard on.
    pub(super) fn link_of(&self, i: usize) -> Option<usize> {
        if self.links.len() <= 1 {
            return (!self.links.is_empty()).then_some(0);
        }
        let b = &self.blimps[i];
        if let Some(ch) = b.channel {
            let on = |l: &LinkView| l.hello.is_some_and(|h| h.channel == ch);
            if let Some(k) = self
                .links
                .iter()
                .position(|l| on(l) && l.state == api::LinkState::Up)
            {
                return Some(k);
            }
            if let Some(k) = self.links.iter().position(on) {
                return Some(k);
            }
        }
        b.heard_link
    }

    /// Capabilities of the link serving blimp `i` (the first link's when none does).
    pub(super) fn caps_of(&self, i: usize) -> Capabilities {
        self.link_of(i)
            .and_then(|k| self.links.get(k))
            .map(|l| l.caps)
            .unwrap_or(self.caps)
    }

    /// The radio channel of blimp `i`: its link's dongle channel, else the roster's.
    pub(super) fn channel_of(&self, i: usize) -> Option<u8> {
        self.link_of(i)
            .and_then(|k| self.links.get(k))
            .and_then(|l| l.hello.map(|h| h.channel))
            .or(self.blimps[i].channel)
    }

    /// Which link an outbound message must go to: unicasts and pins to the link of their
    /// blimp, broadcasts to every link.
    pub fn route(&self, m: &Outbound) -> Route {
        let mac = match m {
            Outbound::Radio(tx) => match tx.dest {
                Dest::Broadcast => return Route::All,
                Dest::Unicast(mac) => mac,
            },
            Outbound::Pin(mac) | Outbound::Unpin(mac) => *mac,
        };
        if self.links.len() <= 1 {
            return Route::Link(0);
        }
        match self.index.get(&mac) {
            Some(&i) => self.link_of(i).map_or(Route::Nowhere, Route::Link),
            None => Route::All,
        }
    }

    pub(super) fn can_transmit(&self) -> Result<(), RpcError> {
        if !self.caps.transmit && !self.links.iter().any(|l| l.caps.transmit) {
            return Err(RpcError::new(
                codes::UNSUPPORTED,
                "this link cannot transmit (replay)",
            ));
        }
        if !self.links.iter().any(|l| l.state == api::LinkState::Up) {
            return Err(RpcError::new(codes::LINK_DOWN, "no dongle link is up"));
        }
        Ok(())
    }

    /// With several links: blimp `i`'s own link must be up.
    pub(super) fn can_reach(&self, i: usize) -> Result<(), RpcError> {
        if self.links.len() <= 1 {
            return Ok(());
        }
        let label = self.blimps[i].label();
        match self.link_of(i) {
            None => Err(RpcError::with_data(
                codes::LINK_DOWN,
                format!(
                    "no dongle serves {label}'s channel {}",
                    self.blimps[i]
                        .channel
                        .map_or_else(|| "?".to_string(), |c| c.to_string())
                ),
                json!({ "blimp": label }),
            )),
            Some(k) if self.links[k].state != "up" => Err(RpcError::with_data(
                codes::LINK_DOWN,
                format!(
                    "the dongle link {} of {label} is {}",
                    self.links[k].name, self.links[k].state
                ),
                json!({ "blimp": label, "link": k }),
            )),
            Some(k) if !self.links[k].caps.transmit => Err(RpcError::new(
                codes::UNSUPPORTED,
                format!("the link {} of {label} cannot transmit", self.links[k].name),
            )),
            Some(_) => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fake::FakeBlimp;
    use crate::swarm::tests::{Drive, Harness, Replies, caps, header_of, hello, legacy_caps};

    /// Two dongles (channels 1 and 6) and blimps on channels 1, 6 and 11 (no dongle there).
    struct Multi {
        st: SwarmState,
        now: Millis,
        /// (link, fake) pairs: the fake sits on that link's channel.
        fakes: Vec<(usize, FakeBlimp)>,
        /// Frames each link carried.
        carried: Vec<Vec<Outbound>>,
        replies: Replies,
        next_req: ReqId,
    }

    impl Multi {
        fn new() -> Self {
            let mut r = Roster::empty(1);
            for (k, ch) in [(1u8, 1u8), (2, 6), (3, 11), (4, 6)] {
                r.add(Member {
                    name: format!("b{k}"),
                    id: k,
                    mac: crate::fake::fake_mac(k),
                    channel: ch,
                })
                .unwrap();
            }
            let mut st = SwarmState::new(r, Timing::default(), 1);
            assert_eq!(st.add_link("d0".into(), caps()), 0);
            assert_eq!(st.add_link("d1".into(), caps()), 1);
            let mut m = Multi {
                st,
                now: 0,
                fakes: vec![
                    (0, FakeBlimp::new(1)),
                    (1, FakeBlimp::new(2)),
                    (1, FakeBlimp::new(4)),
                ],
                carried: vec![Vec::new(), Vec::new()],
                replies: HashMap::new(),
                next_req: 1,
            };
            for (link, ch) in [(0usize, 1u8), (1, 6)] {
                let mut h = hello();
                h.channel = ch;
                h.mac = Mac([9, 9, 9, 9, 9, link as u8]);
                m.input(Input::LinkAt(
                    link,
                    Inbound::Up {
                        link,
                        hello: h,
                        name: format!("d{link}"),
                    },
                ));
            }
            m
        }

        fn input(&mut self, i: Input) {
            let mut out = Vec::new();
            self.st.handle(i, self.now, &mut out);
            let mut queue: VecDeque<Output> = out.into();
            while let Some(o) = queue.pop_front() {
                match o {
                    Output::Link(msg) => {
                        let links: Vec<usize> = match self.st.route(&msg) {
                            Route::Link(k) => vec![k],
                            Route::All => vec![0, 1],
                            Route::Nowhere => vec![],
                        };
                        for k in links {
                            self.carried[k].push(msg.clone());
                            let Outbound::Radio(tx) = &msg else { continue };
                            let mut answers = Vec::new();
                            for (l, f) in self.fakes.iter_mut() {
                                if *l == k {
                                    answers.extend(f.receive(tx.dest, &header_of(tx), &tx.body));
                                }
                            }
                            for a in answers {
                                let mut o2 = Vec::new();
                                self.st.handle(
                                    Input::LinkAt(k, Inbound::Radio(a)),
                                    self.now,
                                    &mut o2,
                                );
                                queue.extend(o2);
                            }
                        }
                    }
                    Output::Reply { req, result } => {
                        self.replies.insert(req, result);
                    }
                    _ => {}
                }
            }
        }

        fn request(&mut self, cmd: Command) -> ReqId {
            let req = self.next_req;
            self.next_req += 1;
            self.input(Input::Request {
                client: 1,
                req,
                cmd,
            });
            req
        }

        fn unicasts_to(&self, link: usize, mac: Mac) -> usize {
            self.carried[link]
                .iter()
                .filter(|m| matches!(m, Outbound::Radio(tx) if tx.dest == Dest::Unicast(mac)))
                .count()
        }
    }

    impl Drive for Multi {
        fn run(&mut self, ms: u64) {
            for _ in 0..ms / 10 {
                self.now += 10;
                if self.now.is_multiple_of(100) {
                    for k in 0..self.fakes.len() {
                        let f = if self.now.is_multiple_of(500) {
                            self.fakes[k].1.heartbeat()
                        } else {
                            self.fakes[k].1.telemetry()
                        };
                        let link = self.fakes[k].0;
                        self.input(Input::LinkAt(link, Inbound::Radio(f)));
                    }
                }
                self.input(Input::Tick);
            }
        }

        fn replies(&mut self) -> &mut Replies {
            &mut self.replies
        }
    }

    #[test]
    fn with_two_dongles_each_blimp_is_reached_through_the_dongle_on_its_roster_channel() {
        let mut m = Multi::new();
        m.run(1500);
        let b2 = crate::fake::fake_mac(2);
        let b1 = crate::fake::fake_mac(1);
        // Routes: unicasts and pins to the blimp's link, broadcasts to every link.
        let uni = |mac| {
            Outbound::Radio(RadioTx {
                dest: Dest::Unicast(mac),
                dst_id: 1,
                swarm: 1,
                priority: mochi_proto::serial::Priority::Command,
                seq: 0,
                ack: 0,
                ack_bits: 0,
                tag: 0,
                body: Body::Stop,
            })
        };
        assert_eq!(m.st.route(&uni(b1)), Route::Link(0));
        assert_eq!(m.st.route(&uni(b2)), Route::Link(1));
        assert_eq!(m.st.route(&Outbound::Pin(b2)), Route::Link(1));
        assert_eq!(m.st.route(&uni(crate::fake::fake_mac(3))), Route::Nowhere);
        assert_eq!(m.st.route(&uni(Mac([7; 6]))), Route::All);
        // A mode switch of b2 is confirmed through link 1 and never sent on link 0.
        let req = m.request(Command::SetMode {
            blimp: "b2".into(),
            mode: Mode::Stop,
        });
        let rs: Vec<api::CommandResult> =
            serde_json::from_value(m.run_until(req, 3000).unwrap()).unwrap();
        let r = &rs[0];
        assert!(r.confirmed, "{r:?}");
        assert!(m.unicasts_to(1, b2) >= 1);
        assert_eq!(m.unicasts_to(0, b2), 0);
        // b3's channel 11 has no dongle: refused, naming the channel.
        let req = m.request(Command::SetMode {
            blimp: "b3".into(),
            mode: Mode::Stop,
        });
        let e = m.run_until(req, 100).unwrap_err();
        assert_eq!(e.code, codes::LINK_DOWN);
        assert!(e.message.contains("channel 11"), "{}", e.message);
        // The snapshot lists both links and says which link serves which blimp.
        let s = m.st.snapshot(m.now);
        assert_eq!(s.links.len(), 2);
        assert_eq!(s.links[1].channel, Some(6));
        let li = |n: &str| {
            s.blimps
                .iter()
                .find(|b| b.name.as_deref() == Some(n))
                .unwrap()
                .link_index
        };
        assert_eq!(
            (li("b1"), li("b2"), li("b3"), li("b4")),
            (Some(0), Some(1), None, Some(1))
        );
        // Airtime: one entry per channel with its link and blimps.
        let a6 = s.airtime.iter().find(|a| a.channel == 6).unwrap();
        assert_eq!((a6.link, a6.blimps), (Some(1), 2));
        assert!(a6.used_fps > 15.0 && !a6.throttled, "{a6:?}");
    }

    #[test]
    fn an_estop_goes_to_every_dongle_and_is_confirmed_by_blimps_on_both() {
        let mut m = Multi::new();
        m.run(1000);
        let req = m.request(Command::EstopAll);
        let broadcasts = |m: &Multi, k: usize| {
            m.carried[k]
                .iter()
                .filter(|o| matches!(o, Outbound::Radio(tx) if tx.dest == Dest::Broadcast))
                .count()
        };
        assert!(broadcasts(&m, 0) >= 1 && broadcasts(&m, 0) == broadcasts(&m, 1));
        let rep: api::EstopReport =
            serde_json::from_value(m.run_until(req, 6000).unwrap()).unwrap();
        for n in ["b1", "b2", "b4"] {
            assert!(rep.confirmed.iter().any(|c| c == n), "{rep:?}");
        }
        // b3 (no dongle on its channel) cannot confirm.
        assert_eq!(rep.unreachable, vec!["b3".to_string()]);
    }

    #[test]
    fn a_blimp_whose_dongle_is_down_is_refused_with_the_link_named() {
        let mut m = Multi::new();
        m.run(600);
        m.input(Input::LinkAt(
            1,
            Inbound::Down {
                link: 1,
                reason: "unplugged".into(),
            },
        ));
        let req = m.request(Command::ManualTake { blimp: "b2".into() });
        let e = m.run_until(req, 100).unwrap_err();
        assert_eq!(e.code, codes::LINK_DOWN);
        assert!(
            e.message.contains("d1") && e.message.contains("down"),
            "{}",
            e.message
        );
        // b1 on the other dongle is still driven.
        let req = m.request(Command::SetMode {
            blimp: "b1".into(),
            mode: Mode::Stop,
        });
        assert!(m.run_until(req, 3000).is_ok());
    }

    #[test]
    fn the_snapshot_shows_each_links_limits() {
        let mut h = Harness::with_caps(2, 2, legacy_caps());
        h.run(600);
        let s = h.st.snapshot(h.now);
        let c = s.links[0].capabilities;
        assert_eq!(
            (c.max_telemetry_hz, c.telemetry_slots),
            (Some(3.0), Some(1))
        );
        assert!(!c.leases && !c.confirmations && !c.read_back);
        assert_eq!(h.view("b1").link_index, Some(0));
        // JSON of an older station (no limits) still parses.
        let old: api::Capabilities = serde_json::from_value(json!({
            "transmit": true, "leases": true, "confirmations": true, "read_back": true,
            "commit": true, "seek": false, "authenticated": true
        }))
        .unwrap();
        assert_eq!(old.max_telemetry_hz, None);
    }
}
