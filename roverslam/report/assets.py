"""The page's inline style sheet and the script that sorts its tables (no input reaches
either)."""

CSS = """
:root{--fg:#1d2330;--mut:#5b6475;--bg:#fbfbfd;--card:#fff;--line:#e2e5ec;--acc:#2f6fdb;
--best:#0b7a3b;--zebra:#f5f7fa;font-family:system-ui,-apple-system,"Segoe UI",Roboto,
"Helvetica Neue",Arial,sans-serif;color:var(--fg);background:var(--bg)}
@media (prefers-color-scheme:dark){:root{--fg:#e6e9ef;--mut:#9aa3b5;--bg:#14171d;--card:#1b1f27;
--line:#2c3240;--acc:#7aa7ff;--best:#5fd08a;--zebra:#1f242d}}
body{margin:0;line-height:1.45}
header,main,footer{max-width:1240px;margin:0 auto;padding:0 24px}
header{padding-top:28px}h1{font-size:1.7rem;margin:0 0 4px}
.sub{color:var(--mut);margin:0 0 8px}
h2{font-size:1.2rem;margin:0 0 10px}h3{font-size:1rem;margin:18px 0 8px}h4{margin:12px 0 6px}
section{background:var(--card);border:1px solid var(--line);border-radius:10px;padding:18px 20px;
margin:18px 0}
.note{color:var(--mut);font-size:.9rem}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:.88rem}
table.sortable th,table.sortable td{padding:5px 9px;border-bottom:1px solid var(--line);
text-align:right;white-space:nowrap}
table.sortable thead th{position:sticky;top:0;background:var(--card);cursor:pointer;
user-select:none;vertical-align:bottom;white-space:normal;min-width:4.5em;max-width:9em;
font-weight:600;border-bottom:2px solid var(--line)}
table.sortable thead th:hover,table.sortable thead th:focus{color:var(--acc);outline:none}
table.sortable thead th[aria-sort=ascending]::after{content:" \\25B2";font-size:.7em}
table.sortable thead th[aria-sort=descending]::after{content:" \\25BC";font-size:.7em}
table.sortable tbody th,table.sortable td.t,table.sortable th[data-type=text]{text-align:left}
table.sortable tbody th{font-weight:600}
table.sortable .name{position:sticky;left:0;background:var(--card);z-index:1}
table.sortable thead th.name{z-index:2;text-align:left}
table.sortable tbody tr:nth-child(even),
table.sortable tbody tr:nth-child(even) .name{background:var(--zebra)}
table.sortable tbody tr:hover{outline:1px solid var(--acc)}
th.rank{color:var(--acc)}
td{font-variant-numeric:tabular-nums}
td.best{font-weight:700;color:var(--best)}
td.na,span.na{color:var(--mut)}
table.kv th{text-align:left;vertical-align:top;padding:3px 12px 3px 0;font-weight:600;
color:var(--mut)}
table.kv td{padding:3px 0}
details{margin:6px 0}summary{cursor:pointer}
details>table.kv,details>pre{margin:6px 0 6px 18px}
pre{white-space:pre-wrap;word-break:break-all;font-size:.8rem;max-height:24em;overflow:auto;
background:var(--zebra);padding:8px;border-radius:6px}
.figs{display:grid;grid-template-columns:repeat(auto-fill,minmax(460px,1fr));gap:16px}
figure{margin:0}figure img{width:100%;height:auto;border:1px solid var(--line);
border-radius:6px;background:#fff}
figcaption{font-size:.85rem;color:var(--mut);margin-top:4px}
footer{color:var(--mut);font-size:.85rem;padding-bottom:32px}
code{font-size:.9em}
@media print{section{break-inside:avoid;border:none}table.sortable thead th{position:static}}
"""

# sorts a table.sortable by the clicked header: numbers by value (data-v), text by locale;
# empty values (missing, NaN) last either way; marks each table data-ready once wired
JS = """
(function(){
function val(c,num){var v=c?c.getAttribute('data-v'):null;if(v===null||v==='')return null;
return num?parseFloat(v):v;}
function sortBy(t,i,th){var asc=th.getAttribute('aria-sort')!=='ascending';
var hs=t.tHead.rows[0].cells;for(var k=0;k<hs.length;k++)hs[k].removeAttribute('aria-sort');
th.setAttribute('aria-sort',asc?'ascending':'descending');
var num=th.getAttribute('data-type')==='num',b=t.tBodies[0];
var rows=Array.prototype.slice.call(b.rows);
rows.sort(function(p,q){var x=val(p.cells[i],num),y=val(q.cells[i],num);
if(x===null||y===null)return (x===null)-(y===null);
var c=num?(x<y?-1:x>y?1:0):x.localeCompare(y);return asc?c:-c;});
for(var r=0;r<rows.length;r++)b.appendChild(rows[r]);}
var ts=document.querySelectorAll('table.sortable');
for(var n=0;n<ts.length;n++)(function(t){var hs=t.tHead.rows[0].cells;
for(var i=0;i<hs.length;i++)(function(th,i){th.tabIndex=0;
th.addEventListener('click',function(){sortBy(t,i,th);});
th.addEventListener('keydown',function(e){if(e.key==='Enter'||e.key===' '){
e.preventDefault();sortBy(t,i,th);}});})(hs[i],i);
t.setAttribute('data-ready','1');})(ts[n]);
})();
"""
