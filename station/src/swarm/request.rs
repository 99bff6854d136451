//! The dispatch of API requests: resolve the blimps a request names, check that they can be
//! commanded, and hand the request to the machine that carries it out.

use super::*;

impl SwarmState {
    /// The blimp `sel` names: a roster name, a radio id or a heard MAC.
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

    /// The blimps `sels` select: each a name, id or MAC, a comma list of them, or `"all"`;
    /// sorted, each once.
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
            // The station answers it from the snapshot's shared text (`station::SnapshotJson`),
            // the same JSON value.
            Command::Snapshot => Ok(Some(to_json(&self.snapshot_at(now))?)),
            Command::Series {
                blimp,
                since_ms,
                fields,
            } => {
                let i = self.resolve(&blimp)?;
                let pts: Vec<_> = self.blimps[i]
                    .series
                    .iter()
                    .filter(|p| newer(p.t_ms, since_ms))
                    .map(|p| p.point(&fields))
                    .collect();
                Ok(Some(to_json(&pts)?))
            }
            Command::Events { since_ms } => {
                let ev: Vec<_> = self
                    .events
                    .iter()
                    .filter(|e| newer(e.t_ms, since_ms))
                    .cloned()
                    .collect();
                Ok(Some(to_json(&ev)?))
            }
            Command::RosterList => Ok(Some(to_json(&self.roster_entries())?)),
            Command::RosterAdd { mac, name } => self.adopt(mac, name, now, out),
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
                    self.end_lease(i, "stopped", now, out);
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
                    self.end_lease(i, "landing", now, out);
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
            Command::ManualTake { blimp } => self.take_manual(client, req, &blimp, now, out),
            Command::ManualInput { blimp, inputs } => {
                self.steer_manual(client, &blimp, inputs, now)
            }
            Command::ManualRelease { blimp, mode } => {
                self.release_manual(client, req, &blimp, mode, now, out)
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

/// `since_ms` of `swarm.series` and `swarm.events`: what came after it, so a client polls with
/// the last `t_ms` it has; 0 (the default) is "from the start", stamped at 0 ms included.
fn newer(t_ms: Millis, since_ms: Millis) -> bool {
    since_ms == 0 || t_ms > since_ms
}
