"use strict";
// The experimenter's view: progress per participant, flagged trials, mean scores, refreshed
// every 5 s. The token is typed, never put in the URL.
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
  }
  $("load").addEventListener("click", () => { load(); setInterval(load, 5000); });
})();
