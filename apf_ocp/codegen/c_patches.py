"""Fixes to the C that CasADi (3.7-3.8) generates, applied to the law's C file after generation.

- **fatrop's callbacks defined twice.**  Each fatrop solver in a file brings its own copy of
  ``casadi_fatrop_cb_write`` and ``casadi_fatrop_cb_flush`` under the same name, so a file with two
  fatrop NLPs (the RH update's and the capture OCP's) does not compile; later copies are dropped.

Two fixes to the HPIPM QP solver (the real-time iteration's QP, ``hybrid.scheme = "rti"``):

- **options never set.**  The generated QP fills HPIPM's ``d_ocp_qp_ipm_arg`` struct field by field
  on the stack (``p.hpipm_options.mu0 = ...``) and copies it over the one HPIPM initialised, but it
  never sets five of its fields (``dual_gap_max``, ``lam0_min``, ``t0_min``, ``t0_init``,
  ``update_fact_exit``): valgrind shows them read uninitialised, and the solver then returns
  controls that break their bounds.  They are set here to HPIPM's own defaults
  (:data:`apf_ocp.guidance.rti.HPIPM_UNSET_DEFAULTS`, what the Python interface runs with).
- **allocation per solve.**  The generated ``casadi_hpipm_solve`` mallocs and frees HPIPM's five
  work areas (dim, qp, sol, arg, ipm workspace) in every call.  Here each becomes a buffer kept
  between calls, grown when a call needs more and never freed: once every QP of the export has run
  (the C runtime's dry run in ``NAME_create``), a solve allocates nothing.  The buffers are shared
  by the QPs of one library (one thread at a time, as the rest of the generated code).

One fix to the DAQP QP solver (the condensed QP of the real-time iteration, guidance/condensing.py):

- **allocation per solve.**  The generated ``casadi_daqp_solve`` calls ``setup_daqp`` (which mallocs
  DAQP's workspace and factorises H) and frees the workspace again in every call.  Here the first call
  of each QP sets DAQP up and keeps it; later calls reset its working set (``reset_daqp_workspace``),
  update the data in place (``update_ldp``: the Cholesky factor of H, M = A R^-1, the bounds, the
  constraint states) and activate the fixed constraints, as ``setup_daqp`` would, so a solve allocates
  nothing once create's dry run has solved every QP.  The workspace is freed with the Function's memory.
"""
from __future__ import annotations

import re
from pathlib import Path

from ..guidance.rti import HPIPM_UNSET_DEFAULTS

#: the buffer helper, put in front of the generated casadi_hpipm_solve
BUFFER = """/* apf-ocp (codegen/c_patches.py): HPIPM's work areas kept between solves, grown, never freed */
static void* apf_ocp_hpipm_buffer(int slot, size_t size) {
  static void* buffer[5];
  static size_t capacity[5];
  if (size > capacity[slot]) {
    free(buffer[slot]);
    buffer[slot] = malloc(size);
    capacity[slot] = buffer[slot] ? size : 0;
  }
  return buffer[slot];
}

"""
SOLVE = "int casadi_hpipm_solve("
#: the last field the generated code sets; the unset ones follow it
LAST_SET = re.compile(r"^(\s*)(\w+)\.hpipm_options\.memsize = 0;$", re.M)


def c_value(value) -> str:
    return str(value) if isinstance(value, int) else repr(float(value))


def patch_hpipm(text: str) -> str:
    """``text`` (a generated C file) with both fixes; unchanged when it has no HPIPM solve or has them.
    Raises RuntimeError when the generated code is not shaped as expected (a CasADi that
    generates HPIPM differently needs this module looked at again)."""
    if SOLVE not in text or "apf_ocp_hpipm_buffer(" in text:  # none, or patched already
        return text
    start = text.index(SOLVE)
    end = text.index("\n}\n", start) + 3
    body = text[start:end]
    mallocs = re.findall(r"void \*(\w+) = malloc\((\w+)\);", body)
    if len(mallocs) != 5:
        raise RuntimeError(f"the generated HPIPM solve has {len(mallocs)} mallocs, not the 5 patched")
    for slot, (var, size) in enumerate(mallocs):
        body = body.replace(f"void *{var} = malloc({size});", f"void *{var} = apf_ocp_hpipm_buffer({slot}, (size_t) {size});")
        body, n = re.subn(rf"^\s*free\({var}\);\n", "", body, flags=re.M)
        if n != 1:
            raise RuntimeError(f"the generated HPIPM solve frees {var} {n} times, not once")
    text = text[:start] + BUFFER + body + text[end:]
    if not LAST_SET.search(text):
        raise RuntimeError("the generated HPIPM options end without 'hpipm_options.memsize = 0;'")

    def unset(m):
        indent, prob = m.group(1), m.group(2)
        lines = [m.group(0)] + [f"{indent}{prob}.hpipm_options.{k} = {c_value(v)};  /* apf-ocp: left unset by CasADi */"
                                for k, v in HPIPM_UNSET_DEFAULTS.items()]
        return "\n".join(lines)
    return LAST_SET.sub(unset, text)


DAQP_SETUP = "  flag = setup_daqp(&d->daqp,&d->work,&(d->res.setup_time));\n"
DAQP_KEPT = """  if (d->work.qp) {  /* apf-ocp (codegen/c_patches.py): DAQP set up once, then updated in place */
    reset_daqp_workspace(&d->work);
    flag = update_ldp(UPDATE_Rinv + UPDATE_M + UPDATE_v + UPDATE_d + UPDATE_sense, &d->work);
    if (flag >= 0) flag = activate_constraints(&d->work);
  } else {
    flag = setup_daqp(&d->daqp,&d->work,&(d->res.setup_time));
  }
"""
DAQP_FREE = "  free_daqp_workspace(&d->work);\n  free_daqp_ldp(&d->work);\n"
DAQP_FREE_MEM = "void casadi_daqp_free_mem(struct casadi_daqp_data* d) {\n}\n"
DAQP_FREE_MEM_KEPT = """void casadi_daqp_free_mem(struct casadi_daqp_data* d) {
  if (d->work.qp) {  /* apf-ocp: the workspace kept between solves */
    d->work.settings = 0;
    free_daqp_workspace(&d->work);
    free_daqp_ldp(&d->work);
    d->work.qp = 0;
  }
}
"""
DAQP_HEADERS = "#include <daqp/api.h>\n"


def patch_daqp(text: str) -> str:
    """``text`` with DAQP's workspace kept between solves; unchanged when it has no DAQP solve or has it.
    Raises RuntimeError when the generated code is not shaped as expected."""
    if "int casadi_daqp_solve(" not in text or "apf-ocp (codegen/c_patches.py): DAQP" in text:
        return text
    for piece in (DAQP_SETUP, DAQP_FREE, DAQP_FREE_MEM, DAQP_HEADERS):
        if text.count(piece) != 1:
            raise RuntimeError(f"the generated DAQP solve is not shaped as patched ({piece.strip()[:40]!r})")
    text = text.replace(DAQP_SETUP, DAQP_KEPT).replace(DAQP_FREE, "").replace(DAQP_FREE_MEM, DAQP_FREE_MEM_KEPT)
    return text.replace(DAQP_HEADERS, DAQP_HEADERS + "#include <daqp/utils.h>\n#include <daqp/daqp.h>\n"
                        "#include <daqp/auxiliary.h>\n")


#: the fatrop callbacks CasADi writes once per fatrop solver, word for word
FATROP_CALLBACKS = ("void casadi_fatrop_cb_write(const char* msg, int num) {\n  CASADI_PRINTF(\"%.*s\", num, msg);\n}\n",
                    "void casadi_fatrop_cb_flush(void) {\n}\n")


def single_definitions(text: str) -> str:
    """``text`` with only the first copy of each of :data:`FATROP_CALLBACKS`."""
    for block in FATROP_CALLBACKS:
        first = text.find(block)
        if first >= 0:
            cut = first + len(block)
            text = text[:cut] + text[cut:].replace(block, "")
    return text


def patch_file(path: Path) -> None:
    """Apply every fix to the C file at ``path`` in place."""
    text = path.read_text()
    patched = single_definitions(patch_daqp(patch_hpipm(text)))
    if patched != text:
        path.write_text(patched)
