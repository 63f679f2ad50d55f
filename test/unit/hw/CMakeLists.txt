# SPDX-License-Identifier: BSD-3-Clause
# Unit tests of hw/ (the simulated chip, channel and scheduler).
