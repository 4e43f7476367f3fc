"""The site's figures are the committed report's (``reports/paper/*.png``): served from there
under ``paper/``, not copied into ``docs/``."""

from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]


def on_files(files, config):
    for png in sorted((ROOT / "reports" / "paper").glob("*.png")):
        files.append(File.generated(config, f"paper/{png.name}", abs_src_path=str(png)))
    return files
