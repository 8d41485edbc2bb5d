// The one top bar of every page: GlassRecon, the pages (Queue, Review, Compare, Benchmark,
// Navigation), the signed-in user with their role, and Sign out. Rendered from
// GET /api/me, so every page shows the same bar and no page repeats its HTML. Links a role
// cannot use are not shown (Review: reviewers and admins), and the page's body gets
// data-role, which app.css / ux.css use to hide other actions of the page that the role
// cannot take ([data-needs="annotate"], [data-needs="review"]).

/** The pages of the bar: [page, label, tooltip, who may use it (null: everyone)]. */
export const PAGES = [
  ["queue", "Queue", "Every sample by status, with the next one to annotate or review", null],
  ["review", "Review", "The next labeled sample waiting for review (reviewers and admins)", "review"],
  ["compare", "Compare", "Alignment methods side by side on one sample", null],
  ["benchmark", "Benchmark", "Table I over the accepted samples, as a background job", null],
  ["nav", "Navigation", "Occupancy maps and robot paths from raw and corrected depth", null],
];

export const ROLE_CAN = {
  annotate: (role) => role === "annotator" || role === "admin",
  review: (role) => role === "reviewer" || role === "admin",
};

/** The page this URL shows: the first path segment (annotate for /annotate/STEM). */
export function currentPage(pathname = location.pathname) {
  const first = pathname.split("/").filter(Boolean)[0] || "queue";
  return first;
}

/** The sample a page shows (?stem= or /page/STEM), or null. */
function currentStem() {
  const q = new URLSearchParams(location.search).get("stem");
  if (q) return q;
  const parts = location.pathname.split("/").filter(Boolean);
  return parts.length >= 2 && ["annotate", "review", "compare"].includes(parts[0])
    ? decodeURIComponent(parts.slice(1).join("/")) : null;
}

function hrefOf(page, stem) {
  if (page === "compare" && stem) return `/compare?stem=${encodeURIComponent(stem)}`;
  if (page === "review") return "/review";
  return `/${page}`;
}

/**
 * Put the bar at the top of the page (once) for `user` ({name, role}); returns it. The
 * sign-out button posts /api/logout (through `logout`) and opens the login page.
 */
export function renderTopbar(user, { logout } = {}) {
  let bar = document.getElementById("appbar");
  if (!bar) {
    bar = document.createElement("nav");
    bar.id = "appbar";
    bar.className = "appbar";
    bar.setAttribute("aria-label", "GlassRecon pages");
    document.body.prepend(bar);
  }
  document.body.classList.add("has-appbar");
  document.body.dataset.role = user.role;
  const here = currentPage();
  const stem = currentStem();
  const brand = document.createElement("a");
  brand.className = "brand";
  brand.href = "/queue";
  brand.textContent = "GlassRecon";
  brand.title = "The sample queue";
  const links = document.createElement("div");
  links.className = "app-links";
  for (const [page, label, tip, needs] of PAGES) {
    if (needs && !ROLE_CAN[needs](user.role)) continue;
    const a = document.createElement("a");
    a.href = hrefOf(page, stem);
    a.textContent = label;
    a.title = tip;
    a.dataset.page = page;
    if (page === here) a.setAttribute("aria-current", "page");
    links.append(a);
  }
  const box = document.createElement("div");
  box.id = "user-box";
  box.className = "user-box";
  const name = document.createElement("span");
  name.className = "user-name";
  name.textContent = user.name;
  const role = document.createElement("span");
  role.className = "user-role badge";
  role.textContent = user.role;
  role.title = user.role === "annotator" ? "annotators annotate and submit samples"
    : user.role === "reviewer" ? "reviewers accept or reject submitted samples"
      : "admins may annotate, review and manage users";
  const out = document.createElement("button");
  out.type = "button";
  out.className = "sign-out";
  out.textContent = "Sign out";
  out.title = "Sign out of GlassRecon";
  out.addEventListener("click", async () => {
    try { if (logout) await logout(); } catch { /* signed out anyway */ }
    location.assign("/login");
  });
  box.append(name, " ", role, " ", out);
  bar.replaceChildren(brand, links, box);
  // a page's own (older) copy of the user box would show the user twice
  for (const old of document.querySelectorAll(".topbar .user-box, .topbar > .brand")) old.remove();
  return bar;
}
