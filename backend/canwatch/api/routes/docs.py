"""``/docs``: API reference rendered in the browser from ``/openapi.json``, fully offline.

FastAPI's default ``/docs`` loads Swagger UI from a CDN, which a pit laptop at an event
(no internet, or a venue network that must not be used) cannot reach. This page is
one self-contained HTML file (inline CSS and script, nothing fetched but
``/openapi.json`` from this server): every endpoint with its parameters and response
schema, and a form to try GET endpoints.
"""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

router = APIRouter(include_in_schema=False)

DOCS_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>canwatch API</title>
<style>
body{font:15px/1.45 system-ui,sans-serif;margin:0 auto;max-width:60rem;padding:1rem;color:#1b1b1b}
h1{font-size:1.4rem} code,pre{font:13px ui-monospace,monospace}
details{border:1px solid #ccc;border-radius:6px;margin:.5rem 0;padding:.3rem .6rem}
summary{cursor:pointer} .m{display:inline-block;min-width:4.2rem;font-weight:700}
.get{color:#0a6} .post{color:#06c} .delete{color:#c30}
pre{background:#f4f4f4;padding:.5rem;overflow:auto;max-height:24rem}
table{border-collapse:collapse} td,th{border-bottom:1px solid #ddd;padding:2px 8px;text-align:left}
input{font:inherit;width:12rem}
</style></head><body>
<h1>canwatch API</h1>
<p>REST endpoints of this server, read from <a href="/openapi.json">/openapi.json</a>.
The WebSocket protocol (<code>/ws</code>) is described in docs/protocol.md.</p>
<div id="ops">loading…</div>
<script>
const el=(t,a={},...c)=>{const e=document.createElement(t);for(const[k,v]of Object.entries(a))e.setAttribute(k,v);
for(const x of c)e.append(x);return e};
function schemaText(s,defs,depth=0){if(!s)return"";if(s.$ref){const n=s.$ref.split("/").pop();
return depth>1?n:n+" "+schemaText(defs[n],defs,depth+1)}
if(s.type==="array")return"["+schemaText(s.items,defs,depth)+"]";
if(s.anyOf)return s.anyOf.map(x=>schemaText(x,defs,depth)).join(" | ");
if(s.enum)return s.enum.map(x=>JSON.stringify(x)).join(" | ");
if(s.properties){const pad="  ".repeat(depth+1);return"{\\n"+Object.entries(s.properties).map(([k,v])=>
pad+k+": "+schemaText(v,defs,depth+1)).join("\\n")+"\\n"+"  ".repeat(depth)+"}"}
return s.type||"any"}
fetch("/openapi.json").then(r=>r.json()).then(api=>{const defs=(api.components||{}).schemas||{};
const root=document.getElementById("ops");root.textContent="";
for(const[path,ops]of Object.entries(api.paths))for(const[method,op]of Object.entries(ops)){
const d=el("details");d.append(el("summary",{},el("span",{class:"m "+method},method.toUpperCase()),
el("code",{},path)," ",op.summary||""));if(op.description)d.append(el("p",{},op.description));
const params=op.parameters||[];if(params.length){const t=el("table");t.append(el("tr",{},el("th",{},"parameter"),
el("th",{},"in"),el("th",{},"type"),el("th",{},method==="get"?"try":"")));
for(const p of params){const inp=el("input",{name:p.name,"data-in":p.in,placeholder:p.required?"required":""});
t.append(el("tr",{},el("td",{},p.name),el("td",{},p.in),el("td",{},el("code",{},schemaText(p.schema,defs))),
el("td",{},method==="get"?inp:"")))}d.append(t)}
for(const[code,resp]of Object.entries(op.responses||{})){const c=((resp.content||{})["application/json"]||{}).schema;
d.append(el("p",{},el("b",{},code+" "),resp.description||""));if(c)d.append(el("pre",{},schemaText(c,defs)))}
if(method==="get"){const out=el("pre");const b=el("button",{},"GET");b.onclick=async()=>{let p=path;const q=new URLSearchParams();
for(const i of d.querySelectorAll("input"))if(i.value){if(i.dataset.in==="path")p=p.replace("{"+i.name+"}",
encodeURIComponent(i.value));else q.set(i.name,i.value)}const r=await fetch(p+(q.size?"?"+q:""));
const txt=await r.text();let body=txt;try{body=JSON.stringify(JSON.parse(txt),null,1)}catch(e){}
out.textContent=r.status+" "+r.statusText+"\\n"+body.slice(0,20000)};d.append(b,out)}root.append(d)}})
.catch(e=>{document.getElementById("ops").textContent="could not load /openapi.json: "+e});
</script></body></html>
"""


@router.get("/docs", response_class=HTMLResponse)
def docs() -> HTMLResponse:
    return HTMLResponse(DOCS_HTML)
