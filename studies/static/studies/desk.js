// The study page's live figures: every 15 s while the tab is visible, the conditions'
// counts, the stimuli's generation (done / total, time left) and the report's state are
// read from the desk's JSON view and written in place.
(() => {
  "use strict";
  const desk = document.getElementById("desk");
  if (!desk || !desk.dataset.progressUrl) return;
  const url = desk.dataset.progressUrl;

  const showReport = (report) => {
    const box = document.getElementById("desk-report");
    if (!box) return;
    box.className = `desk-note desk-report-${report.status}`;
    const label = document.createElement("span");
    label.className = "desk-label";
    label.textContent = "Report";
    let body;
    if (report.status === "failed") {
      body = document.createElement("strong");
      body.className = "errornote";
      body.textContent = `report failed: ${report.error}`;
    } else if (report.url) {
      body = document.createElement("a");
      body.href = report.url;
      body.target = "_blank";
      body.rel = "noopener";
      body.textContent = report.label;
    } else {
      body = document.createTextNode(report.label);
    }
    box.replaceChildren(label, document.createTextNode(" "), body);
  };

  const showGroups = (groups) => {
    for (const row of groups) {
      const tr = [...desk.querySelectorAll("tr[data-group]")].find((el) => el.dataset.group === row.group);
      if (!tr) continue;
      for (const cell of tr.querySelectorAll("[data-key]")) {
        const value = row[cell.dataset.key];
        if (value !== undefined) cell.textContent = String(value);
      }
      const bar = tr.querySelector("progress");
      if (bar) bar.value = Math.min(row.completed, row.target);
    }
  };

  const showGeneration = (generation) => {
    const box = document.getElementById("desk-generation");
    if (!box || !generation) return;
    const bar = box.querySelector("progress");
    bar.max = generation.total;
    bar.value = generation.done;
    box.querySelector('[data-gen="count"]').textContent = `${generation.done} / ${generation.total} done`;
    box.querySelector('[data-gen="failed"]').textContent = generation.failed ? `· ${generation.failed} failed` : "";
    box.querySelector('[data-gen="eta"]').textContent = `· ${generation.eta}`;
    box.classList.toggle("desk-generation-finished", generation.finished);
  };

  const refresh = async () => {
    if (document.hidden) return;
    try {
      const response = await fetch(url, { credentials: "same-origin", headers: { Accept: "application/json" } });
      if (!response.ok) return;
      const data = await response.json();
      showGroups(data.groups || []);
      if (data.report) showReport(data.report);
      showGeneration(data.generation);
    } catch (error) {
      // Offline for a moment: the next tick tries again.
    }
  };
  window.setInterval(refresh, 15000);
  document.addEventListener("visibilitychange", refresh);
})();
