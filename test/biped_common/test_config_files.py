"""The config search path shared by the bridge's loader and the ROS nodes."""

from __future__ import annotations

from pathlib import Path

from biped_common.config_files import CONFIG_DIR_ENV, config_search_dirs, shipped_config


def test_env_dir_first_then_the_source_tree(tmp_path, monkeypatch):
    monkeypatch.setenv(CONFIG_DIR_ENV, str(tmp_path))
    dirs = config_search_dirs()
    assert dirs[0] == tmp_path
    assert dirs[1] == Path(__file__).resolve().parents[2] / 'config'
    assert shipped_config('fastdds_localhost.xml') == dirs[1] / 'fastdds_localhost.xml'
    assert shipped_config('no_such.yaml') is None


def test_a_site_packages_install_searches_its_prefix_share(tmp_path, monkeypatch):
    monkeypatch.delenv(CONFIG_DIR_ENV, raising=False)
    site = tmp_path / 'prefix' / 'lib' / 'python3.12' / 'site-packages'
    dirs = config_search_dirs(site)
    assert dirs[:2] == [site / 'config',
                        tmp_path / 'prefix' / 'share' / 'biped_balance' / 'config']
