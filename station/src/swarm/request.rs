//! The dispatch of API requests: resolve the blimps a request names, check that they can be
//! commanded, and hand the request to the machine that carries it out.

use super::*;

impl SwarmState {
    pub(super) fn resolve(&self, sel: &str) -> Result<usize, RpcError> {
        let s = sel.trim();
        if let Some(m) = self.roster.members.iter().find(|m| m.name == s)
            && let Some(&i) = self.index.get(&m.mac)
        {
            return Ok(i);
        }
        if let Ok(id) = s.parse::<u8>()
            && let Some(i) = self.blimps.iter().position(|b| b.id == Some(id))
        {
            return Ok(i);
        }
        if let Ok(mac) = s.parse::<Mac>()
            && let Some(&i) = self.index.get(&mac)
        {
            return Ok(i);
        }
        Err(RpcError::with_data(
            codes::UNKNOWN_BLIMP,
            format!("no blimp {s:?} (not a roster name, radio id or heard MAC)"),
            json!({ "blimp": s }),
        ))
    }

    pub(super) fn resolve_many(&self, sels: &[String]) -> Result<Vec<usize>, RpcError> {
        if sels.is_empty() {
            return Err(RpcError::invalid_params("no blimps selected (use \"all\")"));
        }
        let mut v = Vec::new();
        for s in sels {
            for part in s.split(',').map(str::trim) {
                if part.is_empty() {
                    return Err(RpcError::invalid_params(
                        "empty blimp name in the selection (use names, ids, MACs or \"all\")",
                    ));
                }
                if part == "all" {
                    v.extend(0..self.blimps.len());
                } else {
                    v.push(self.resolve(part)?);
                }
            }
        }
        v.sort_unstable();
        v.dedup();
        Ok(v)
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

    pub(super) fn on_request(
        &mut self,
        client: ClientId,
        req: ReqId,
        cmd: Command,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let r = self.request(client, req, cmd, now, out);
        match r {
            Ok(Some(v)) => out.push(Output::Reply { req, result: Ok(v) }),
            Ok(None) => {} // answered later
            Err(e) => out.push(Output::Reply {
                req,
                result: Err(e),
            }),
        }
    }

    pub(super) fn client_name(&self, c: ClientId) -> String {
        self.clients
            .get(&c)
            .cloned()
            .unwrap_or_else(|| format!("client-{c}"))
    }

    pub(super) fn request(
        &mut self,
        client: ClientId,
        req: ReqId,
        cmd: Command,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> Result<Option<serde_json::Value>, RpcError> {
        match cmd {
            Command::Hello { name } => {
                let n = if name.trim().is_empty() {
                    format!("client-{client}")
                } else {
                    name
                };
                self.clients.insert(client, n.clone());
                Ok(Some(json!({ "client": n })))
            }
            Command::Snapshot => Ok(Some(to_json(&self.snapshot_at(now))?)),
            Command::Series { blimp, since_ms } => {
                let i = self.resolve(&blimp)?;
                let pts: Vec<_> = self.blimps[i]
                    .series
                    .iter()
                    .filter(|p| p.t_ms > since_ms)
                    .copied()
                    .collect();
                Ok(Some(to_json(&pts)?))
            }
            Command::Events { since_ms } => {
                let ev: Vec<_> = self
                    .events
                    .iter()
                    .filter(|e| e.t_ms > since_ms)
                    .cloned()
                    .collect();
                Ok(Some(to_json(&ev)?))
            }
            Command::RosterList => Ok(Some(to_json(&self.roster_entries())?)),
            Command::RosterAdd { mac, name } => {
                let Some(&i) = self.index.get(&mac) else {
                    return Err(RpcError::new(
                        codes::UNKNOWN_BLIMP,
                        format!("blimp {mac} has not been heard"),
                    ));
                };
                if self.roster.by_mac(&mac).is_some() {
                    return Err(RpcError::invalid_params(format!(
                        "{mac} is already in the roster"
                    )));
                }
                let id = match self.blimps[i].heard_id.filter(|id| {
                    mochi_proto::ids::is_blimp_id(*id)
                        && self.roster.members.iter().all(|m| m.id != *id)
                }) {
                    Some(id) => id,
                    None => self
                        .roster
                        .free_id()
                        .ok_or_else(|| RpcError::new(codes::INTERNAL_ERROR, "no free radio id"))?,
                };
                let name = name.unwrap_or_else(|| format!("blimp-{id:02}"));
                // The channel of the dongle that heard it (several dongles), else the first.
                let channel = self.blimps[i]
                    .heard_link
                    .and_then(|k| self.links.get(k))
                    .and_then(|l| l.hello.map(|h| h.channel))
                    .or_else(|| self.links.iter().find_map(|l| l.hello.map(|h| h.channel)))
                    .unwrap_or(1);
                let m = Member {
                    name: name.clone(),
                    id,
                    mac,
                    channel,
                };
                self.roster
                    .add(m.clone())
                    .map_err(RpcError::invalid_params)?;
                let b = &mut self.blimps[i];
                b.name = Some(name.clone());
                b.id = Some(id);
                b.channel = Some(channel);
                out.push(Output::RosterChanged);
                self.event(
                    now,
                    "info",
                    Some(name.clone()),
                    "adopted",
                    format!("{mac} adopted as {name} (id {id})"),
                    out,
                );
                Ok(Some(to_json(&api::RosterEntry {
                    name,
                    id,
                    mac: mac.to_string(),
                    channel,
                })?))
            }
            Command::SetMode { blimp, mode } => {
                if mode == Mode::Manual {
                    return Err(RpcError::invalid_params("use manual.take to enter Manual"));
                }
                let targets = self.commandable_many(&blimp, client)?;
                if targets.is_empty() {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, targets.len());
                for i in targets {
                    self.start_cmd(i, g, Body::SetMode(mode), Expect::Mode(mode), now, out);
                }
                Ok(None)
            }
            Command::Stop { blimp } => {
                self.can_transmit()?;
                let targets = self.resolve_many(std::slice::from_ref(&blimp))?;
                for &i in &targets {
                    self.can_reach(i)?;
                }
                if targets.is_empty() {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, targets.len());
                for i in targets {
                    if let Some(l) = self.blimps[i].lease.take() {
                        self.lease_ended(i, &l, "stopped", now, out);
                    }
                    self.start_cmd(i, g, Body::Stop, Expect::Stopped, now, out);
                }
                Ok(None)
            }
            Command::Land { blimp } => {
                self.can_transmit()?;
                let all = blimp.trim() == "all";
                let targets = self.resolve_many(std::slice::from_ref(&blimp))?;
                if all {
                    self.send_broadcast(Body::Land(LandScope::All), now, out);
                }
                if targets.is_empty() {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, targets.len());
                for i in targets {
                    if let Some(l) = self.blimps[i].lease.take() {
                        self.lease_ended(i, &l, "landing", now, out);
                    }
                    self.start_cmd(
                        i,
                        g,
                        Body::Land(LandScope::One),
                        Expect::Mode(Mode::Land),
                        now,
                        out,
                    );
                }
                Ok(None)
            }
            Command::Service { blimp, req: sreq } => {
                let targets = self.commandable_many(&blimp, client)?;
                if targets.is_empty() {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, targets.len());
                for i in targets {
                    self.start_cmd(i, g, Body::Service(sreq), Expect::Service, now, out);
                }
                Ok(None)
            }
            Command::ManualTake { blimp } => {
                let i = self.commandable(&blimp, client)?;
                let caps = self.caps_of(i);
                let holder = self.client_name(client);
                if let Some(l) = &self.blimps[i].lease {
                    // Already ours: answer at once.
                    let r = api::CommandResult {
                        blimp: self.blimps[i].label(),
                        confirmed: l.confirmed,
                        attempts: 0,
                        elapsed_ms: 0,
                        detail: Some("already held by this client".into()),
                    };
                    return Ok(Some(to_json(&r)?));
                }
                // Start from where the blimp is: hold height and yaw, no thrust.
                let inputs = match self.blimps[i].telemetry {
                    Some((t, _)) => ManualInputs {
                        height_sp: t.height,
                        yaw_sp: t.yaw,
                        fx: 0.0,
                        aux: 0.0,
                    },
                    None => ManualInputs::default(),
                };
                self.blimps[i].lease = Some(Lease {
                    client,
                    holder: holder.clone(),
                    inputs,
                    last_input: now,
                    last_sent: None,
                    recent: VecDeque::new(),
                    confirmed: false,
                    // A link that cannot confirm (the legacy transceiver) answers at once.
                    take_req: caps.confirmations.then_some(req),
                    started: now,
                });
                out.push(Output::Link(Outbound::Pin(self.blimps[i].mac)));
                self.renew_lease(i, now, out);
                self.blimp_event(
                    i,
                    now,
                    "info",
                    "manual_take",
                    |l| format!("{holder} takes {l} into Manual"),
                    out,
                );
                if !caps.leases {
                    self.blimp_event(
                        i,
                        now,
                        "warn",
                        "manual_no_lease",
                        |l| {
                            format!(
                                "{l}: this link has no Manual lease: the blimp keeps its last \
                                 command if the station goes away"
                            )
                        },
                        out,
                    );
                }
                if caps.confirmations {
                    return Ok(None);
                }
                let r = api::CommandResult {
                    blimp: self.blimps[i].label(),
                    confirmed: false,
                    attempts: 1,
                    elapsed_ms: 0,
                    detail: Some("sent; this link cannot confirm".into()),
                };
                Ok(Some(to_json(&r)?))
            }
            Command::ManualInput { blimp, inputs } => {
                let i = self.resolve(&blimp)?;
                let label = self.blimps[i].label();
                match self.blimps[i].lease.as_mut() {
                    Some(l) if l.client == client => {
                        if !(inputs.height_sp.is_finite()
                            && inputs.yaw_sp.is_finite()
                            && inputs.fx.is_finite()
                            && inputs.aux.is_finite())
                        {
                            return Err(RpcError::invalid_params(
                                "setpoints must be finite numbers",
                            ));
                        }
                        l.inputs = ManualInputs {
                            fx: inputs.fx.clamp(-1.0, 1.0),
                            aux: inputs.aux.clamp(-1.0, 1.0),
                            ..inputs
                        };
                        l.last_input = now;
                        Ok(Some(json!(true)))
                    }
                    Some(l) => Err(lease_held(&label, &l.holder)),
                    None => Err(RpcError::new(
                        codes::NOT_HOLDER,
                        format!("{label} is not in Manual; manual.take first"),
                    )),
                }
            }
            Command::ManualRelease { blimp, mode } => {
                let i = self.resolve(&blimp)?;
                let label = self.blimps[i].label();
                match &self.blimps[i].lease {
                    Some(l) if l.client == client => {}
                    Some(l) => return Err(lease_held(&label, &l.holder)),
                    None => {
                        return Err(RpcError::new(
                            codes::NOT_HOLDER,
                            format!("{label} is not held by this client"),
                        ));
                    }
                }
                if let Some(l) = self.blimps[i].lease.take() {
                    self.lease_ended(i, &l, "released", now, out);
                }
                self.can_transmit()?;
                let mode = if mode == Mode::Manual {
                    Mode::Auto
                } else {
                    mode
                };
                self.start_mode(i, req, mode, now, out);
                Ok(None)
            }
            Command::EstopAll => {
                self.can_transmit()?;
                self.start_estop(Some(req), now, out);
                Ok(None)
            }
            Command::EstopRelease => self.release_estop(req, now, out),
            Command::Params { blimps, plan } => {
                self.request_params(client, req, &blimps, plan, now, out)
            }
        }
    }

    /// The blimp `sel` names, when `client` may command it now: a link can transmit, the
    /// e-stop is not latched, the blimp is reachable and no other client holds it in Manual.
    pub(super) fn commandable(&self, sel: &str, client: ClientId) -> Result<usize, RpcError> {
        self.can_transmit()?;
        self.refuse_if_latched()?;
        let i = self.resolve(sel)?;
        self.can_reach(i)?;
        self.refuse_if_leased_by_other(i, client)?;
        Ok(i)
    }

    /// The blimps `sel` selects (one, a comma list or `"all"`), when `client` may command
    /// every one of them now (see [`Self::commandable`]); nothing is sent otherwise.
    pub(super) fn commandable_many(
        &self,
        sel: &str,
        client: ClientId,
    ) -> Result<Vec<usize>, RpcError> {
        self.can_transmit()?;
        self.refuse_if_latched()?;
        let targets = self.resolve_many(std::slice::from_ref(&sel.to_string()))?;
        for &i in &targets {
            self.can_reach(i)?;
            self.refuse_if_leased_by_other(i, client)?;
        }
        Ok(targets)
    }
}
