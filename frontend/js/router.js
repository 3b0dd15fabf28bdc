// Hash routing: "#/recordings/9" -> {name: "recording", params: {id: 9}, query: {}}.

const ROUTES = [
  ["athletes", /^\/athletes\/?$/, []],
  ["progress", /^\/athletes\/(\d+)\/progress\/?$/, ["id"]],
  ["athlete", /^\/athletes\/(\d+)\/?$/, ["id"]],
  ["live", /^\/sessions\/(\d+)\/live\/?$/, ["id"]],
  ["session", /^\/sessions\/(\d+)\/?$/, ["id"]],
  ["recording", /^\/recordings\/(\d+)\/?$/, ["id"]],
  ["compare", /^\/compare\/?$/, []],
  ["login", /^\/login\/?$/, []],
  ["setup", /^\/setup\/?$/, []],
  ["users", /^\/users\/?$/, []],
  ["audit", /^\/audit\/?$/, []],
];

/** Parse a location hash into a route; unknown paths give {name: "notfound"}. */
export function parseHash(hash) {
  const raw = (hash || "").replace(/^#/, "") || "/athletes";
  const [path, queryString = ""] = raw.split("?");
  const query = Object.fromEntries(new URLSearchParams(queryString));
  for (const [name, pattern, keys] of ROUTES) {
    const match = pattern.exec(path);
    if (match) {
      const params = {};
      keys.forEach((key, i) => { params[key] = Number(match[i + 1]); });
      return { name, params, query, path };
    }
  }
  return { name: "notfound", params: {}, query, path };
}

/** Build a hash link: link("compare", {a: 9, b: 12}) -> "#/compare?a=9&b=12". */
export function href(path, query) {
  const qs = query ? new URLSearchParams(
    Object.entries(query).filter(([, v]) => v !== undefined && v !== null && v !== "")).toString() : "";
  return `#${path}${qs ? `?${qs}` : ""}`;
}
