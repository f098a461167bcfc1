// The page's calls: the form posted to /v1/estimate, the answer shown (measurements
// with their definitions, warnings, overlays, the fitted body in 3D, downloads), a
// refusal shown in plain words. The bearer token, where the service asks for one,
// is asked for once and kept for this tab only.
"use strict";

const MEASUREMENTS = [
  ["height_m", "height", "m", "floor (lowest point) to crown (highest point)"],
  ["volume_l", "volume", "L", "volume enclosed by the body's surface"],
  ["mass_kg", "mass", "kg", "volume × density"],
  ["chest_circ_m", "chest girth", "m", "tape around the torso through the bust points, arms excluded"],
  ["waist_circ_m", "waist girth", "m", "tape around the torso at its narrowest level (natural waist)"],
  ["hip_circ_m", "hip girth", "m", "tape around hips and buttocks at their greatest protrusion"],
  ["neck_circ_m", "neck girth", "m", "tape around the neck, halfway up, across its axis"],
  ["upper_arm_circ_m", "upper-arm girth", "m", "tape around the left upper arm, midway shoulder to elbow"],
  ["thigh_circ_m", "thigh girth", "m", "tape around the left thigh, 2 cm below the crotch"],
  ["inseam_m", "inside leg", "m", "crotch to floor"],
  ["shoulder_breadth_m", "shoulder breadth", "m", "straight distance between the shoulder tips"],
  ["arm_length_m", "arm length", "m", "shoulder tip to elbow to wrist, left arm"],
];

const REASONS = {
  bad_request: "The form is missing something or has a value that cannot be read.",
  unauthorized: "This service needs its access token.",
  too_large: "A photo is too large (in bytes or pixels).",
  unusable: "The photos or cameras could not be used.",
  poor_fit: "The fitted body does not match the photos well enough, so its measurements would be wrong.",
  busy: "The service is busy.",
  timeout: "The estimate took too long.",
  internal: "Something went wrong on the server.",
};

const $ = (id) => document.getElementById(id);

function token() { return sessionStorage.getItem("bodyshape-token"); }

function authHeaders() {
  const t = token();
  return t ? { Authorization: "Bearer " + t } : {};
}

function askToken() {
  const t = window.prompt("This service needs its access token:");
  if (t) sessionStorage.setItem("bodyshape-token", t.trim());
  return !!t;
}

function formData() {
  const data = new FormData();
  for (const el of $("form").elements) {
    if (!el.name) continue;
    if (el.type === "file") {
      if (el.files.length) data.append(el.name, el.files[0]);
    } else if (el.value !== "") {
      data.append(el.name, el.value);
    }
  }
  return data;
}

function post(url, data, onUpload) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", url);
    for (const [k, v] of Object.entries(authHeaders())) xhr.setRequestHeader(k, v);
    xhr.upload.onprogress = (e) => { if (e.lengthComputable) onUpload(e.loaded / e.total); };
    xhr.onload = () => {
      let body = null;
      try { body = JSON.parse(xhr.responseText); } catch (_) { body = null; }
      resolve({ status: xhr.status, body, retryAfter: xhr.getResponseHeader("Retry-After") });
    };
    xhr.onerror = () => reject(new Error("the server could not be reached"));
    xhr.send(data);
  });
}

async function fetchBlob(id, name) {
  const r = await fetch(`/v1/results/${id}/${name}`, { headers: authHeaders() });
  if (!r.ok) throw new Error(`${name}: ${r.status}`);
  return r.blob();
}

function showRefusal(status, body, retryAfter) {
  const reason = body && body.error ? body.error.reason : "internal";
  const message = body && body.error ? body.error.message : `HTTP ${status}`;
  const box = $("refusal");
  box.hidden = false;
  box.replaceChildren();
  const h = document.createElement("strong");
  h.textContent = REASONS[reason] || "The estimate was refused.";
  const p = document.createElement("p");
  p.textContent = message + (retryAfter ? ` Try again in ${retryAfter} s.` : "");
  box.append(h, p);
}

function showMeasurements(result) {
  const body = $("measurements").querySelector("tbody");
  body.replaceChildren();
  for (const [key, label, unit, definition] of MEASUREMENTS) {
    if (typeof result[key] !== "number") continue;
    const tr = document.createElement("tr");
    tr.dataset.key = key;
    const digits = unit === "m" ? 3 : 1;
    let value = `${result[key].toFixed(digits)} ${unit}`;
    if (key === "mass_kg" && typeof result.mass_sd_kg === "number") value += ` ± ${result.mass_sd_kg.toFixed(1)}`;
    for (const text of [label, value, definition]) {
      const td = document.createElement("td");
      td.textContent = text;
      tr.append(td);
    }
    body.append(tr);
  }
  const warnings = $("warnings");
  warnings.replaceChildren();
  for (const w of result.warnings || []) {
    const li = document.createElement("li");
    li.textContent = w;
    warnings.append(li);
  }
}

async function showFiles(id, files, result) {
  const links = $("downloads");
  links.replaceChildren(document.createTextNode("Download: "));
  for (const name of ["result.json", "mesh.glb", "mesh.obj", "mesh_standard.obj", "report.html"]) {
    if (!files.includes(name)) continue;
    const a = document.createElement("a");
    a.textContent = name;
    a.href = "#";
    a.onclick = async (e) => {
      e.preventDefault();
      const url = URL.createObjectURL(await fetchBlob(id, name));
      const tmp = document.createElement("a");
      tmp.href = url;
      tmp.download = name;
      tmp.click();
      URL.revokeObjectURL(url);
    };
    links.append(a, document.createTextNode(" "));
  }
  const overlays = $("overlays");
  overlays.replaceChildren();
  for (const view of Object.keys((result.fit || {}).silhouette_iou || {})) {
    const name = `overlay_${view}.png`;
    if (!files.includes(name)) continue;
    const figure = document.createElement("figure");
    const img = document.createElement("img");
    img.alt = `${view}: the fitted body's outline over the mask`;
    img.src = URL.createObjectURL(await fetchBlob(id, name));
    const caption = document.createElement("figcaption");
    caption.textContent = `${view}: IoU ${result.fit.silhouette_iou[view].toFixed(3)}`;
    figure.append(img, caption);
    overlays.append(figure);
  }
  if (files.includes("mesh.glb")) {
    const glb = await (await fetchBlob(id, "mesh.glb")).arrayBuffer();
    window.bodyshapeViewer.show($("viewer"), glb);
  }
}

async function submit(event) {
  event.preventDefault();
  $("refusal").hidden = true;
  $("result").hidden = true;
  const button = $("submit");
  const progress = $("progress");
  const status = $("status");
  button.disabled = true;
  progress.hidden = false;
  progress.removeAttribute("value");
  const started = Date.now();
  const tick = setInterval(() => { status.textContent = `fitting… ${((Date.now() - started) / 1000).toFixed(0)} s`; }, 250);
  try {
    let answer;
    for (let attempt = 0; attempt < 2; attempt++) {
      answer = await post("/v1/estimate", formData(), (f) => {
        progress.value = f;
        status.textContent = f < 1 ? `uploading ${(f * 100).toFixed(0)}%` : "fitting…";
      });
      if (answer.status !== 401 || !askToken()) break;
    }
    clearInterval(tick);
    if (answer.status !== 200 || !answer.body) {
      showRefusal(answer.status, answer.body, answer.retryAfter);
      status.textContent = "";
      return;
    }
    const { id, result, files } = answer.body;
    showMeasurements(result);
    $("result").hidden = false;
    status.textContent = `done in ${((Date.now() - started) / 1000).toFixed(1)} s`;
    await showFiles(id, files, result);
    document.body.dataset.state = "done";
  } catch (e) {
    showRefusal(0, { error: { reason: "internal", message: e.message } });
    status.textContent = "";
  } finally {
    clearInterval(tick);
    progress.hidden = true;
    button.disabled = false;
  }
}

function dropTargets() {
  for (const label of document.querySelectorAll(".drop")) {
    const input = label.querySelector("input");
    label.addEventListener("dragover", (e) => { e.preventDefault(); label.classList.add("over"); });
    label.addEventListener("dragleave", () => label.classList.remove("over"));
    label.addEventListener("drop", (e) => {
      e.preventDefault();
      label.classList.remove("over");
      if (e.dataTransfer.files.length) input.files = e.dataTransfer.files;
    });
  }
}

$("form").addEventListener("submit", submit);
dropTargets();
