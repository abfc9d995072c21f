"use strict";
// The participant page: the window's screens (consent, instructions, practice, trials,
// breaks, done) over the server's API. The server owns the position: the page asks it where
// to start, sends each trial once it is answered, and moves on only when the server says the
// trial is stored. Retries send the same body, which the server stores at most once.
(function () {
  const $ = (id) => document.getElementById(id);
  const screens = ["loading", "id", "consent", "instructions", "trial", "break", "done", "error"];
  let config = null;   // GET /api/config
  let session = null;  // POST /api/start
  let participant = "";
  let onEnter = null;  // what Enter does on the current screen

  function show(name) {
    for (const s of screens) $("screen-" + s).hidden = s !== name;
    onEnter = null;
  }
  function fail(message) {
    show("error");
    $("error-text").textContent = message;
  }
  async function api(method, path, body) {
    const init = { method, headers: {} };
    if (body !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    const r = await fetch(path, init);
    const data = await r.json().catch(() => ({}));
    return { ok: r.ok, status: r.status, data };
  }
  const sleep = (ms) => new Promise((res) => setTimeout(res, ms));

  document.addEventListener("keydown", (e) => {
    if (!$("screen-trial").hidden) { trialKey(e); return; }
    if (e.key === "Enter" && onEnter && e.target.tagName !== "BUTTON") { e.preventDefault(); onEnter(); }
  });

  async function init() {
    const r = await api("GET", "/api/config");
    if (!r.ok) { fail(r.data.error || "The server did not answer."); return; }
    config = r.data;
    document.title = config.title;
    const params = new URLSearchParams(location.search);
    const id = config.id_parameters.map((p) => params.get(p)).find((v) => v);
    if (id) { chooseParticipant(id); return; }
    show("id");
    const go = () => { const v = $("id-input").value.trim(); if (v) chooseParticipant(v); };
    $("id-go").onclick = go;
    onEnter = go;
    $("id-input").focus();
  }

  function chooseParticipant(id) {
    participant = id;
    // A token kept by this tab continues its sitting (a reload): no consent screen again.
    if (sessionStorage.getItem("lacelab-token:" + id)) { start({}); return; }
    show("consent");
    $("title").textContent = config.title;
    $("consent-text").textContent = config.consent.trim();
    const box = $("consent-box");
    const update = () => { $("consent-go").disabled = !box.checked; };
    box.onchange = update;
    update();
    const go = () => {
      if (!box.checked) return;
      const age = $("age-band").value.trim(), gender = $("gender").value.trim();
      start({ age_band: age || null, gender: gender || null });
    };
    $("consent-go").onclick = go;
    onEnter = go;
    box.focus();
  }

  async function start(extra) {
    show("loading");
    const token = sessionStorage.getItem("lacelab-token:" + participant);
    let r;
    try {
      r = await api("POST", "/api/start", Object.assign({ participant, token }, extra));
    } catch (e) {
      fail("The server cannot be reached. Reload the page to try again; your answers so far are saved.");
      return;
    }
    if (!r.ok) { fail(r.data.error || ("HTTP " + r.status)); return; }
    session = r.data;
    sessionStorage.setItem("lacelab-token:" + participant, session.token);
    if (session.done) { done(session.completion); return; }
    instructions();
  }

  function instructions() {
    show("instructions");
    const practice = session.next_trial === 0 && session.experiment.practice.length > 0;
    $("instructions-text").textContent = session.experiment.instructions.trim();
    $("instructions-go").textContent = practice ? "Begin the practice" : "Begin";
    const go = () => (practice ? runPractice(0) : runTrial(session.next_trial, false));
    $("instructions-go").onclick = go;
    onEnter = go;
    $("instructions-go").focus();
  }

  // ---- trials --------------------------------------------------------------------------

  let trial = null; // the trial on screen

  function stimulusInfo(id) {
    return session.experiment.stimuli.find((s) => s.id === id) || null;
  }
  const pad4 = (k) => String(k).padStart(4, "0");
  async function loadFrames(id) {
    const info = stimulusInfo(id);
    if (!info) return null;
    const images = [];
    for (let k = 0; k < info.frames; k++) {
      const img = new Image();
      img.src = "/stimuli/" + encodeURIComponent(id) + "/frame-" + pad4(k) + ".png";
      images.push(img);
    }
    await Promise.all(images.map((img) => img.decode()));
    return { info, images };
  }

  function buildRows() {
    const ex = session.experiment;
    const head = $("rows").querySelector("thead");
    const body = $("rows").querySelector("tbody");
    head.replaceChildren();
    body.replaceChildren();
    const hr = document.createElement("tr");
    hr.appendChild(document.createElement("th"));
    for (const l of ex.labels) { const th = document.createElement("th"); th.textContent = l; hr.appendChild(th); }
    head.appendChild(hr);
    ex.word_pairs.forEach((wp, row) => {
      const tr = document.createElement("tr");
      tr.id = "row-" + row;
      const label = document.createElement("td");
      label.className = "label";
      label.textContent = "more " + wp.positive + " (rather than " + wp.negative + ")";
      tr.appendChild(label);
      ex.labels.forEach((l, k) => {
        const td = document.createElement("td");
        const input = document.createElement("input");
        input.type = "radio";
        input.name = "wp-" + row;
        input.value = String(ex.ratings[k]);
        input.setAttribute("aria-label", wp.positive + " / " + wp.negative + ": " + l);
        input.tabIndex = -1;
        input.onchange = () => { setRating(row, ex.ratings[k]); };
        td.appendChild(input);
        tr.appendChild(td);
      });
      body.appendChild(tr);
    });
  }

  function setRating(row, value) {
    trial.ratings[row] = value;
    trial.focus = row;
    refreshRows();
  }
  function refreshRows() {
    const ex = session.experiment;
    ex.word_pairs.forEach((wp, row) => {
      const tr = $("row-" + row);
      tr.classList.toggle("focus", row === trial.focus);
      for (const input of tr.querySelectorAll("input")) {
        input.checked = trial.ratings[row] !== null && Number(input.value) === trial.ratings[row];
      }
    });
    const all = trial.ratings.every((r) => r !== null);
    $("next").disabled = !all || trial.sending;
    $("answer-all").hidden = all;
  }

  function trialKey(e) {
    if (!trial || trial.sending) return;
    const ex = session.experiment;
    // The choices are the scale's stored ratings in label order: −2..2 on five points,
    // −1 and 1 on a forced choice (which has no midpoint to start from).
    const n = ex.word_pairs.length, choices = ex.ratings;
    const digit = Number(e.key);
    if (e.key === "ArrowUp") trial.focus = Math.max(0, trial.focus - 1);
    else if (e.key === "ArrowDown") trial.focus = Math.min(n - 1, trial.focus + 1);
    else if (Number.isInteger(digit) && digit >= 1 && digit <= choices.length) trial.ratings[trial.focus] = choices[digit - 1];
    else if (e.key === "ArrowLeft" || e.key === "ArrowRight") {
      const left = e.key === "ArrowLeft";
      const v = trial.ratings[trial.focus];
      let i;
      if (v === null) i = choices.includes(0) ? choices.indexOf(0) : (left ? choices.length / 2 - 1 : choices.length / 2);
      else i = Math.max(0, Math.min(choices.length - 1, choices.indexOf(v) + (left ? -1 : 1)));
      trial.ratings[trial.focus] = choices[i];
    } else if (e.key === "Enter") {
      if (trial.ratings.every((r) => r !== null)) next();
    } else return;
    e.preventDefault();
    refreshRows();
  }

  // Both views are drawn from one requestAnimationFrame clock: the frame index is a function
  // of the time since the first callback, the same for both canvases.
  function play() {
    const t = trial;
    const rate = (t.views[0] || t.views[1]) ? (t.views[0] || t.views[1]).info.frame_rate_hz : 0;
    const count = Math.max(t.views[0] ? t.views[0].images.length : 0, t.views[1] ? t.views[1].images.length : 0);
    if (!rate || !count) { t.playing = false; return; }
    t.playing = true;
    let t0 = null, prev = -1, lastTs = null;
    const step = (ts) => {
      if (trial !== t) return;
      if (t0 === null) { t0 = ts; if (t.startedAt === null) t.startedAt = performance.now(); }
      if (lastTs !== null) t.intervals.push(ts - lastTs);
      lastTs = ts;
      const k = Math.floor(((ts - t0) / 1000) * rate);
      if (k >= count) {
        t.record.frames_due += count;
        if (prev < count - 1) t.record.frames_dropped += count - 1 - prev;
        t.playing = false;
        $("replay").disabled = t.replaysLeft <= 0;
        return;
      }
      if (k !== prev) {
        const drawn = [];
        t.views.forEach((v, side) => {
          if (!v) return;
          const j = Math.min(k, v.images.length - 1);
          const canvas = $("view-" + side);
          canvas.getContext("2d").drawImage(v.images[j], 0, 0, canvas.width, canvas.height);
          drawn.push(j);
        });
        if (drawn.length === 2) t.record.max_skew_frames = Math.max(t.record.max_skew_frames, Math.abs(drawn[0] - drawn[1]));
        t.record.frames_shown += 1;
        if (k > prev + 1) t.record.frames_dropped += k - prev - 1;
        prev = k;
      }
      requestAnimationFrame(step);
    };
    requestAnimationFrame(step);
  }

  async function showPair(pair, label, practice, index) {
    show("trial");
    $("progress").textContent = label;
    $("trial-error").textContent = "";
    trial = {
      pair, practice, index, ratings: session.experiment.word_pairs.map(() => null), focus: 0,
      sending: false, views: [null, null], startedAt: null, intervals: [], playing: false,
      replaysLeft: session.experiment.replays,
      record: { frames_due: 0, frames_shown: 0, frames_dropped: 0, max_skew_frames: 0, refresh_hz: 0,
        user_agent: navigator.userAgent.slice(0, 512), window_width: innerWidth, window_height: innerHeight, replays: 0 },
    };
    buildRows();
    refreshRows();
    // Nothing of the previous pair stays on screen while this one loads.
    for (let side = 0; side < 2; side++) {
      const canvas = $("view-" + side);
      canvas.getContext("2d").clearRect(0, 0, canvas.width, canvas.height);
    }
    $("replay").disabled = true;
    $("preload").hidden = false;
    const t = trial;
    try {
      t.views = await Promise.all([loadFrames(pair.first), loadFrames(pair.second)]);
    } catch (e) {
      if (trial === t) $("trial-error").textContent = "The animations did not load; reload the page to try again.";
      return;
    }
    if (trial !== t) return;
    $("preload").hidden = true;
    for (let side = 0; side < 2; side++) {
      const v = t.views[side];
      if (v) { $("view-" + side).width = v.info.width; $("view-" + side).height = v.info.height; }
    }
    if (t.startedAt === null && !t.views[0] && !t.views[1]) t.startedAt = performance.now();
    play();
  }
  $("replay").onclick = () => {
    if (!trial || trial.playing || trial.replaysLeft <= 0) return;
    trial.replaysLeft -= 1;
    trial.record.replays += 1;
    $("replay").disabled = true;
    play();
  };

  function runPractice(k) {
    const practice = session.experiment.practice;
    if (k >= practice.length) { runTrial(session.next_trial, false); return; }
    showPair(practice[k], "Practice " + (k + 1) + " of " + practice.length + " (not recorded)", k, null);
  }

  function runTrial(index, afterTrial) {
    if (index >= session.n_trials) { done(session.completion); return; }
    const every = session.experiment.break_every;
    if (afterTrial && every && index > 0 && index % every === 0) {
      show("break");
      $("break-text").textContent = "Your answers so far are saved. Rest as long as you like; the next one is pair " + (index + 1) + " of " + session.n_trials + ".";
      const go = () => runTrial(index, false);
      $("break-go").onclick = go;
      onEnter = go;
      $("break-go").focus();
      return;
    }
    showPair(session.trials[index], "Pair " + (index + 1) + " of " + session.n_trials, null, index);
  }

  function median(xs) {
    if (!xs.length) return 0;
    const s = xs.slice().sort((a, b) => a - b);
    return s[Math.floor(s.length / 2)];
  }

  async function next() {
    const t = trial;
    if (t.practice !== null) { runPractice(t.practice + 1); return; }
    t.sending = true;
    refreshRows();
    const med = median(t.intervals);
    t.record.refresh_hz = med > 0 ? Math.round((1000 / med) * 10) / 10 : 0;
    const ratings = {};
    session.experiment.word_pairs.forEach((wp, row) => { ratings[wp.id] = t.ratings[row]; });
    const body = {
      participant, token: session.token, trial: t.index, ratings,
      response_ms: t.startedAt === null ? null : Math.round(performance.now() - t.startedAt),
      presentation: t.record,
    };
    // The same body until the server answers: it stores the trial at most once.
    for (let attempt = 0; ; attempt++) {
      let r;
      try {
        r = await api("POST", "/api/trial", body);
      } catch (e) {
        $("trial-error").textContent = "Saving… (the connection failed; trying again)";
        await sleep(Math.min(8000, 500 * 2 ** attempt));
        continue;
      }
      if (r.ok) {
        session.next_trial = r.data.next_trial;
        if (r.data.done) { done(r.data.completion); return; }
        runTrial(r.data.next_trial, true);
        return;
      }
      if (r.status >= 500 || r.status === 429) {
        $("trial-error").textContent = "Saving… (" + (r.data.error || ("HTTP " + r.status)) + ")";
        await sleep(Math.min(8000, 500 * 2 ** attempt));
        continue;
      }
      fail(r.data.error || ("HTTP " + r.status));
      return;
    }
  }
  $("next").onclick = () => { if (trial && !trial.sending) next(); };

  // Shown only once the server has stored the last trial.
  function done(completion) {
    trial = null;
    show("done");
    if (completion && completion.code) {
      $("completion-code").hidden = false;
      $("code").textContent = completion.code;
    }
    if (completion && completion.redirect) {
      $("completion-redirect").hidden = false;
      $("redirect-link").href = completion.redirect;
      setTimeout(() => location.assign(completion.redirect), 5000);
    }
  }

  init().catch((e) => fail("The page could not start: " + e));
})();
