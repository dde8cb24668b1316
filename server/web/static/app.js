// posetrack-bench pages: sortable leaderboards and live submission status. No dependencies.
"use strict";

// Leaderboards: a header click re-sorts the rows in place when every row is on the page
// (data-complete="true"); otherwise the header link asks the server for the new order.
function sortTable(table, th) {
  const key = th.dataset.key;
  const numeric = th.dataset.numeric === "true" && key !== "rank";
  const current = th.getAttribute("aria-sort");
  // A column's first click uses its natural order: errors (data-descending="false") ascend.
  const natural = th.dataset.descending ? th.dataset.descending === "true" : numeric;
  const descending = current ? current === "ascending" : natural;
  const index = Array.from(th.parentNode.children).indexOf(th);
  const body = table.tBodies[0];
  const rows = Array.from(body.rows);
  const value = (row) => row.cells[index].dataset.value;
  const present = rows.filter((r) => value(r) !== "");
  const missing = rows.filter((r) => value(r) === "");  // missing values last, either direction
  present.sort((a, b) => {
    const x = value(a), y = value(b);
    const order = numeric || key === "rank" ? Number(x) - Number(y) : x.localeCompare(y);
    return descending ? -order : order;
  });
  for (const row of present.concat(missing)) body.appendChild(row);
  for (const other of th.parentNode.children) other.removeAttribute("aria-sort");
  th.setAttribute("aria-sort", descending ? "descending" : "ascending");
  const link = th.querySelector("a.sort");
  if (link) {
    const url = new URL(link.href, location.href);
    url.searchParams.set("sort", key + (descending ? ":asc" : ":desc"));
    link.href = url.pathname + url.search;
  }
}

function initTables() {
  for (const table of document.querySelectorAll("table.board[data-complete='true']")) {
    for (const th of table.tHead.rows[0].cells) {
      const link = th.querySelector("a.sort");
      if (!link) continue;
      link.addEventListener("click", (event) => {
        event.preventDefault();
        sortTable(table, th);
        history.replaceState(null, "", link.href);
      });
    }
  }
}

// Submission pages: poll the status while queued or running; reload once it changes to a
// final state so the results (or the errors) appear.
function initStatus() {
  const output = document.getElementById("status");
  if (!output || !output.dataset.poll) return;
  const poll = async () => {
    try {
      const response = await fetch(output.dataset.poll, { credentials: "same-origin", cache: "no-store" });
      if (response.ok) {
        const body = await response.json();
        if (body.status !== output.dataset.status) {
          output.dataset.status = body.status;
          output.textContent = body.status;
          output.className = "status status-" + body.status;
          if (["finished", "failed", "cancelled"].includes(body.status)) {
            location.reload();
            return;
          }
        }
      }
    } catch (error) {
      // The server may be restarting; keep polling.
    }
    setTimeout(poll, 1000);
  };
  setTimeout(poll, 1000);
}

// Leaderboards served while their rebuild is still running say so; fetch the fresh one shortly.
function initUpdating() {
  const section = document.getElementById("board-section");
  if (section && section.dataset.fresh === "false") setTimeout(() => location.reload(), 1000);
}

document.addEventListener("DOMContentLoaded", () => { initTables(); initStatus(); initUpdating(); });
