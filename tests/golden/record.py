"""Record the golden results: metrics of every shipped scenario x configuration, and a small
fixed-seed campaign's runs.csv + summary.json (issue 11 item 0).

    source scripts/env.sh && python tests/golden/record.py

Writes tests/golden/metrics.json and tests/golden/campaign/; the commit they come from is
recorded beside them. Re-run only in a commit of its own that says why each figure moved.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from golden_common import (CAMPAIGN_ARGS, campaign_figures, matrix_metrics,   # noqa: E402
                           shipped_scenarios)


def main() -> int:
    commit = subprocess.run(['git', 'rev-parse', 'HEAD'], capture_output=True, text=True,
                            cwd=HERE).stdout.strip()
    dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                           capture_output=True, text=True, cwd=HERE).stdout.strip()
    metrics = matrix_metrics(shipped_scenarios())
    (HERE / 'metrics.json').write_text(json.dumps(
        {'commit': commit, 'dirty': bool(dirty), 'runs': metrics}, indent=1, sort_keys=True) + '\n')
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'camp'
        from ftc_tools.cli import main as cli
        code = cli(['campaign', *CAMPAIGN_ARGS, '--out', str(out)])
        if code:
            return code
        dest = HERE / 'campaign'
        shutil.rmtree(dest, ignore_errors=True)
        dest.mkdir()
        figures = campaign_figures(out)
        (dest / 'figures.json').write_text(json.dumps(
            {'commit': commit, 'dirty': bool(dirty), 'args': CAMPAIGN_ARGS, **figures},
            indent=1, sort_keys=True) + '\n')
        shutil.copy(out / 'runs.csv', dest / 'runs.csv')
    print(f'golden results of {commit}{" (dirty)" if dirty else ""} written to {HERE}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
