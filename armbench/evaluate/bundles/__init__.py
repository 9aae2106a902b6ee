"""Results that travel: submission bundles, ``armbench verify`` and the leaderboard site.

The top room: it runs evaluations through :mod:`armbench.evaluate.api`.

- :mod:`~armbench.evaluate.bundles.bundle`: making and opening a bundle;
- :mod:`~armbench.evaluate.bundles.bundlefiles`: the manifest and safe reading of files and zips;
- :mod:`~armbench.evaluate.bundles.provenance`: versions, platform and source digest;
- :mod:`~armbench.evaluate.bundles.verify`: re-executing a bundle's units;
- :mod:`~armbench.evaluate.bundles.site`: the static leaderboard site.
"""
