// The live monitor: every live session of the server, refreshed from /api/admin/live each second.

const body = document.getElementById("live-rows");
const status = document.getElementById("status");
const POLL_MS = 1000;

const fixed = (x, digits = 1) => (x === null || x === undefined ? "–" : x.toFixed(digits));

/** A table cell with a main line and, optionally, a smaller second one. */
function cell(main, detail = null, className = "") {
  const td = document.createElement("td");
  if (className) td.className = className;
  td.append(document.createTextNode(main));
  if (detail !== null && detail !== "") {
    const small = document.createElement("small");
    small.textContent = detail;
    td.append(small);
  }
  return td;
}

function link(href, text) {
  const a = document.createElement("a");
  a.href = href;
  a.textContent = text;
  return a;
}

function connection(c) {
  if (c.state === "reconnecting") {
    const left = c.grace_left === null ? "" : `${Math.ceil(c.grace_left)} s of grace left`;
    return cell("reconnecting", left, "conn-reconnecting");
  }
  if (c.state === "hidden") return cell("hidden", "the episode waits", "conn-hidden");
  return cell(c.state, null, `conn-${c.state}`);
}

/** The current episode's attention: seconds hidden and idle (and paused), events. */
function attention(a) {
  const paused = a.paused_s > 0 ? ` · paused ${fixed(a.paused_s)} s` : "";
  const td = cell(`${fixed(a.hidden_s)} / ${fixed(a.idle_s)}`, `${a.events} events${paused}`, "num");
  td.dataset.testid = "attention";
  return td;
}

function row(p) {
  const tr = document.createElement("tr");
  tr.dataset.participant = String(p.participant_id);
  tr.dataset.testid = "live-row";
  const i = p.interactions;
  const c = p.connection;
  const page = p.page ? `${p.page.kind}` : "–";
  const pageDetail = p.page ? `page ${p.page.index + 1} of ${p.page.pages}` : null;
  const run = p.phase === "familiarization" ? "familiarization" : p.run ? `${p.run} / ${p.runs}` : "–";
  const episode = p.episode === null ? "between" : `${p.episode} / ${p.episodes}`;
  // Which server process holds the session (several share one database behind a proxy).
  const where = p.process ? `${p.study ?? ""} · ${p.process.name}` : p.study;
  const participant = cell("", where);
  participant.prepend(link(p.links.participant, p.code));
  if (p.pilot) {
    // A simulated participant of `coachable pilot`: not one of the study's data.
    const mark = document.createElement("span");
    mark.className = "pilot";
    mark.textContent = " pilot";
    participant.firstChild.after(mark);
    tr.dataset.pilot = "true";
  }
  const links = document.createElement("td");
  links.append(link(p.links.live, "live view"));
  if (p.links.replay) links.append(document.createElement("br"), link(p.links.replay, "replay"));
  tr.append(
    participant,
    cell(page, pageDetail),
    cell(p.condition, `${p.env}, ${p.kinds.join(" + ")}, ${p.step_wait_ms} ms`),
    cell(run),
    cell(episode, p.running ? "running" : "waiting"),
    cell(p.step === null ? "–" : String(p.step), null, "num"),
    cell(fixed(p.step_rate), null, "num"),
    cell(`${i.good} / ${i.bad} · ${i.advice} · ${i.veto}`, `${p.refused} refused`),
    attention(p.attention),
    connection(c),
    cell(`${fixed(c.rtt_min_ms)} / ${fixed(c.rtt_recent_ms)}`, null, "num"),
    cell(fixed(c.offset_ms), c.drift_ppm === null ? null : `${fixed(c.drift_ppm)} ppm`, "num"),
    cell(
      `${p.frames.sent} / ${p.frames.shown} / ${p.frames.dropped}`,
      `total ${p.frames_total.sent} / ${p.frames_total.shown} / ${p.frames_total.dropped}`,
      "num",
    ),
    cell(p.lateness_p99_ms === null ? "–" : `${fixed(p.lateness_p99_ms)} ms`, null, "num"),
    links,
  );
  return tr;
}

function render(participants) {
  if (participants.length === 0) {
    const tr = document.createElement("tr");
    const td = cell("No participant is training right now.");
    td.colSpan = 15;
    tr.append(td);
    body.replaceChildren(tr);
  } else {
    body.replaceChildren(...participants.map(row));
  }
  const n = participants.length;
  status.textContent = `${n} live session${n === 1 ? "" : "s"} · updated ${new Date().toLocaleTimeString()}`;
  status.className = "status";
}

async function poll() {
  try {
    const response = await fetch("/api/admin/live", { credentials: "same-origin" });
    if (response.status === 401) {
      location.href = "/admin/login";
      return;
    }
    if (!response.ok) throw new Error(`HTTP ${response.status}`);
    render((await response.json()).participants);
  } catch (err) {
    status.textContent = `The server did not answer (${err.message}); trying again.`;
    status.className = "status problem";
  }
  setTimeout(poll, POLL_MS);
}

poll();
