"use strict";
// The experimenter's view: progress per participant, flagged trials, the Scheffé scale values
// with their yardsticks, mean scores, refreshed every 5 s. The token is typed, never put in the URL.
(function () {
  const $ = (id) => document.getElementById(id);
  function cell(row, text) { const td = document.createElement("td"); td.textContent = text; row.appendChild(td); }
  async function load() {
    const token = $("token").value.trim();
    const r = await fetch("/api/progress", { headers: { Authorization: "Bearer " + token } });
    const body = await r.json().catch(() => ({}));
    if (!r.ok) { $("status").textContent = body.error || ("HTTP " + r.status); return; }
    $("status").textContent = "";
    const tbody = $("participants").querySelector("tbody");
    tbody.replaceChildren();
    for (const p of body.participants) {
      const tr = document.createElement("tr");
      cell(tr, p.participant); cell(tr, p.answered); cell(tr, p.n_trials); cell(tr, p.sittings);
      cell(tr, p.completed_at || ""); cell(tr, p.flagged_trials.join(" "));
      tbody.appendChild(tr);
    }
    const sbody = $("scores").querySelector("tbody");
    sbody.replaceChildren();
    for (const [wp, scores] of body.mean_scores) {
      const tr = document.createElement("tr");
      cell(tr, wp);
      cell(tr, scores.map(([s, v]) => s + " " + v.toFixed(2)).join("  "));
      sbody.appendChild(tr);
    }
    await loadScales(token);
  }
  async function loadScales(token) {
    const r = await fetch("/api/scales", { headers: { Authorization: "Bearer " + token } });
    const body = await r.json().catch(() => ({}));
    if (!r.ok) { $("scale-note").textContent = body.error || ("HTTP " + r.status); return; }
    $("scale-note").textContent = body.note || (body.method + " method, " + body.judgements + " judgements");
    const fmt = (v) => (v === null || v === undefined) ? "—" : v.toFixed(3);
    const tbody = $("scales").querySelector("tbody");
    tbody.replaceChildren();
    for (const w of body.scales) {
      const tr = document.createElement("tr");
      const values = Object.entries(w.scale_values)
        .sort((a, b) => (b[1] ?? -Infinity) - (a[1] ?? -Infinity))
        .map(([s, v]) => s + " " + (v === null ? "—" : (v >= 0 ? "+" : "") + v.toFixed(3)));
      cell(tr, w.word_pair); cell(tr, values.join("  "));
      cell(tr, fmt(w.yardstick_05)); cell(tr, fmt(w.yardstick_01));
      cell(tr, w.n_participants); cell(tr, w.n_judgements);
      tbody.appendChild(tr);
    }
  }
  $("load").addEventListener("click", () => { load(); setInterval(load, 5000); });
})();
