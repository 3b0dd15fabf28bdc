// The knee-angle methods as the server lists them (GET /api/methods): every method choice and
// label on the dashboard comes from here, none is written into a page.
import { api } from "./api.js";

let methodsPromise = null;

/** [{name, label, needs_calibration, default}], fetched once per page load. */
export function loadMethods() {
  if (!methodsPromise) {
    methodsPromise = api.methods().catch((e) => { methodsPromise = null; throw e; });
  }
  return methodsPromise;
}

/** The label of method `name` ("Fusion (default)"), or the name itself if the server has no such method (pure). */
export function methodLabel(methods, name) {
  const m = (methods || []).find((x) => x.name === name);
  return m ? m.label : String(name ?? "–");
}

/** {name: label} in the server's order, for a <select> (pure). */
export function methodOptions(methods) {
  return Object.fromEntries((methods || []).map((m) => [m.name, m.label]));
}

/** The server's default method's name (pure). */
export function defaultMethod(methods) {
  const m = (methods || []).find((x) => x.default) || (methods || [])[0];
  return m ? m.name : null;
}

/** The methods other than `name` (pure). */
export function otherMethods(methods, name) {
  return (methods || []).filter((m) => m.name !== name);
}
