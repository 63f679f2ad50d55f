/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * Radio configuration tables. Every constant below is from the DW1000 User Manual; the
 * section is named next to it.
 */
#include <errno.h>
#include <stddef.h>

#include "dw1000_regs.h"
#include "dw1000_tune.h"

/* Per-channel values, one row per channel 1, 2, 3, 4, 5, 7. */
struct chan_row {
	uint32_t centre_khz; /* channel centre frequency */
	uint32_t rf_txctrl;  /* §2.5.5.7, §7.2.41 */
	uint32_t fs_pllcfg;  /* §7.2.44 */
	/* Table 20, TX_POWER reference values: {16 MHz, 64 MHz} manual and smart. */
	uint32_t power_manual[2];
	uint32_t power_smart[2];
	/* Preamble codes allowed at {16 MHz, 64 MHz} PRF (IEEE 802.15.4-2011 §14), as bit masks
	 * of code numbers. */
	uint32_t codes[2];
	uint8_t channel;
	uint8_t tc_pgdelay; /* §2.5.5.8, §7.2.43 */
	uint8_t fs_plltune; /* §2.5.5.9, §7.2.44 */
	uint8_t rf_rxctrlh; /* §7.2.41: 0xD8 narrow band, 0xBC wide (ch 4, 7) */
};

#define BITS(a, b)        ((1u << (a)) | (1u << (b)))
#define BITS4(a, b, c, d) (BITS(a, b) | BITS(c, d))

static const struct chan_row chan_rows[] = {
	{.channel = 1,
	 .centre_khz = 3494400,
	 .rf_txctrl = 0x00005C40u,
	 .tc_pgdelay = 0xC9,
	 .fs_pllcfg = 0x09000407u,
	 .fs_plltune = 0x1E,
	 .rf_rxctrlh = 0xD8,
	 .power_manual = {0x75757575u, 0x67676767u},
	 .power_smart = {0x15355575u, 0x07274767u},
	 .codes = {BITS(1, 2), BITS4(9, 10, 11, 12)}},
	{.channel = 2,
	 .centre_khz = 3993600,
	 .rf_txctrl = 0x00045CA0u,
	 .tc_pgdelay = 0xC2,
	 .fs_pllcfg = 0x08400508u,
	 .fs_plltune = 0x26,
	 .rf_rxctrlh = 0xD8,
	 .power_manual = {0x75757575u, 0x67676767u},
	 .power_smart = {0x15355575u, 0x07274767u},
	 .codes = {BITS(3, 4), BITS4(9, 10, 11, 12)}},
	{.channel = 3,
	 .centre_khz = 4492800,
	 .rf_txctrl = 0x00086CC0u,
	 .tc_pgdelay = 0xC5,
	 .fs_pllcfg = 0x08401009u,
	 .fs_plltune = 0x56,
	 .rf_rxctrlh = 0xD8,
	 .power_manual = {0x6F6F6F6Fu, 0x8B8B8B8Bu},
	 .power_smart = {0x0F2F4F6Fu, 0x2B4B6B8Bu},
	 .codes = {BITS(5, 6), BITS4(9, 10, 11, 12)}},
	{.channel = 4,
	 .centre_khz = 3993600,
	 .rf_txctrl = 0x00045C80u,
	 .tc_pgdelay = 0x95,
	 .fs_pllcfg = 0x08400508u,
	 .fs_plltune = 0x26,
	 .rf_rxctrlh = 0xBC,
	 .power_manual = {0x5F5F5F5Fu, 0x9A9A9A9Au},
	 .power_smart = {0x1F1F3F5Fu, 0x3A5A7A9Au},
	 .codes = {BITS(7, 8), BITS4(17, 18, 19, 20)}},
	{.channel = 5,
	 .centre_khz = 6489600,
	 .rf_txctrl = 0x001E3FE0u,
	 .tc_pgdelay = 0xC0,
	 .fs_pllcfg = 0x0800041Du,
	 .fs_plltune = 0xBE,
	 .rf_rxctrlh = 0xD8,
	 .power_manual = {0x48484848u, 0x85858585u},
	 .power_smart = {0x0E082848u, 0x25456585u},
	 .codes = {BITS(3, 4), BITS4(9, 10, 11, 12)}},
	{.channel = 7,
	 .centre_khz = 6489600,
	 .rf_txctrl = 0x001E7DE0u,
	 .tc_pgdelay = 0x93,
	 .fs_pllcfg = 0x0800041Du,
	 .fs_plltune = 0xBE,
	 .rf_rxctrlh = 0xBC,
	 .power_manual = {0x92929292u, 0xD1D1D1D1u},
	 .power_smart = {0x32527292u, 0x5171B1D1u},
	 .codes = {BITS(7, 8), BITS4(17, 18, 19, 20)}},
};

/* §7.2.47: LDE_REPC per preamble code 1..24 (divide by 8 at 110 kb/s). */
static const uint16_t lde_repc[25] = {
	0,       0x5998u, 0x5998u, 0x51EAu, 0x428Eu, 0x451Eu, 0x2E14u, 0x8000u, 0x51EAu,
	0x28F4u, 0x3332u, 0x3AE0u, 0x3D70u, 0x3AE0u, 0x35C2u, 0x2B84u, 0x35C2u, 0x3332u,
	0x35C2u, 0x35C2u, 0x47AEu, 0x3AE0u, 0x3850u, 0x30A2u, 0x3850u,
};

/* §7.2.40.5: DRX_TUNE2 per {16, 64 MHz} and PAC {8, 16, 32, 64}. */
static const uint32_t drx_tune2[2][4] = {
	{0x311A003Cu, 0x331A0052u, 0x351A009Au, 0x371A011Du},
	{0x313B006Bu, 0x333B00BEu, 0x353B015Eu, 0x373B0296u},
};

static const struct chan_row *chan_row(uint8_t channel)
{
	for (size_t i = 0; i < sizeof(chan_rows) / sizeof(chan_rows[0]); i++) {
		if (chan_rows[i].channel == channel) {
			return &chan_rows[i];
		}
	}
	return NULL;
}

void dw1000_radio_default(struct dw1000_radio *r)
{
	r->channel = 2;
	r->prf_mhz = 64;
	r->preamble_len = 128;
	r->preamble_code = 9;
	r->data_rate_kbps = 6800;
	r->smart_power = false;
	r->tx_power = 0;
}

/* TX_FCTRL TXPSR (bits 19:18) and PE (bits 21:20) as one 4-bit field, §7.2.10. */
static int psr_pe(uint16_t preamble_len, uint32_t *out)
{
	switch (preamble_len) {
	case 64:
		*out = 0x1;
		return 0;
	case 128:
		*out = 0x5;
		return 0;
	case 256:
		*out = 0x9;
		return 0;
	case 512:
		*out = 0xD;
		return 0;
	case 1024:
		*out = 0x2;
		return 0;
	case 1536:
		*out = 0x6;
		return 0;
	case 2048:
		*out = 0xA;
		return 0;
	case 4096:
		*out = 0x3;
		return 0;
	default:
		return -EINVAL;
	}
}

int dw1000_radio_check(const struct dw1000_radio *r, const char **why)
{
	const char *w = NULL;
	const struct chan_row *c = chan_row(r->channel);
	uint32_t psr;

	if (c == NULL) {
		w = "channel must be 1, 2, 3, 4, 5 or 7";
	} else if (r->prf_mhz != 16 && r->prf_mhz != 64) {
		w = "prf_mhz must be 16 or 64";
	} else if (psr_pe(r->preamble_len, &psr) != 0) {
		w = "preamble_length must be 64, 128, 256, 512, 1024, 1536, 2048 or 4096";
	} else if (r->data_rate_kbps != 110 && r->data_rate_kbps != 850 &&
		   r->data_rate_kbps != 6800) {
		w = "data_rate_kbps must be 110, 850 or 6800";
	} else if (r->preamble_code == 0 || r->preamble_code > 24 ||
		   !(c->codes[r->prf_mhz == 64] & (1u << r->preamble_code))) {
		w = "preamble_code not allowed for this channel and PRF (IEEE 802.15.4-2011 §14)";
	} else if (r->data_rate_kbps == 110 && r->preamble_len < 1024) {
		/* Table 6 recommends 1024 symbols or more at 110 kb/s; shorter ones are refused. */
		w = "110 kb/s needs a preamble of at least 1024 symbols";
	}
	if (why != NULL) {
		*why = w;
	}
	return w == NULL ? 0 : -EINVAL;
}

uint16_t dw1000_pac_symbols(uint16_t preamble_len)
{
	if (preamble_len <= 128) {
		return 8;
	}
	if (preamble_len <= 512) {
		return 16;
	}
	if (preamble_len <= 1024) {
		return 32;
	}
	return 64;
}

uint16_t dw1000_sfd_symbols(uint16_t data_rate_kbps)
{
	return data_rate_kbps == 110 ? 64 : 8;
}

double dw1000_channel_hz(uint8_t channel)
{
	const struct chan_row *c = chan_row(channel);

	return c == NULL ? 0.0 : (double)c->centre_khz * 1e3;
}

int dw1000_tuning_for(const struct dw1000_radio *r, struct dw1000_tuning *t)
{
	if (dw1000_radio_check(r, NULL) != 0) {
		return -EINVAL;
	}
	const struct chan_row *c = chan_row(r->channel);
	const unsigned prf64 = r->prf_mhz == 64;
	const uint16_t pac = dw1000_pac_symbols(r->preamble_len);
	uint32_t psr = 0;
	uint32_t br = r->data_rate_kbps == 110 ? 0u : (r->data_rate_kbps == 850 ? 1u : 2u);
	unsigned pac_idx = pac == 8 ? 0u : (pac == 16 ? 1u : (pac == 32 ? 2u : 3u));

	(void)psr_pe(r->preamble_len, &psr);
	t->chan_ctrl = ((uint32_t)r->channel << DW1000_CHAN_CTRL_TX_CHAN_SHIFT) |
		       ((uint32_t)r->channel << DW1000_CHAN_CTRL_RX_CHAN_SHIFT) |
		       ((prf64 ? 2u : 1u) << DW1000_CHAN_CTRL_RXPRF_SHIFT) |
		       ((uint32_t)r->preamble_code << DW1000_CHAN_CTRL_TX_PCODE_SHIFT) |
		       ((uint32_t)r->preamble_code << DW1000_CHAN_CTRL_RX_PCODE_SHIFT);
	t->tx_fctrl = (br << DW1000_TX_FCTRL_TXBR_SHIFT) | DW1000_TX_FCTRL_TR |
		      ((prf64 ? 2u : 1u) << DW1000_TX_FCTRL_TXPRF_SHIFT) |
		      (psr << DW1000_TX_FCTRL_TXPSR_SHIFT);
	t->sys_cfg_set = (r->data_rate_kbps == 110 ? DW1000_SYS_CFG_RXM110K : 0u) |
			 (r->smart_power ? 0u : DW1000_SYS_CFG_DIS_STXP);
	t->agc_tune1 = prf64 ? 0x889Bu : 0x8870u; /* §2.5.5.1 */
	t->agc_tune2 = 0x2502A907u;               /* §2.5.5.2 */
	t->agc_tune3 = 0x0035u;                   /* §7.2.36.7 */
	/* §7.2.40.2, standard SFD */
	t->drx_tune0b = r->data_rate_kbps == 110 ? 0x000Au : 0x0001u;
	t->drx_tune1a = prf64 ? 0x008Du : 0x0087u; /* §7.2.40.3 */
	/* §7.2.40.4 */
	if (r->data_rate_kbps == 110) {
		t->drx_tune1b = 0x0064u;
	} else if (r->preamble_len == 64 && r->data_rate_kbps == 6800) {
		t->drx_tune1b = 0x0010u;
	} else {
		t->drx_tune1b = 0x0020u;
	}
	t->drx_tune2 = drx_tune2[prf64][pac_idx]; /* §2.5.5.3 */
	/* §7.2.40.7: SFD timeout = preamble length + 1 + SFD length - PAC size */
	t->drx_sfdtoc =
		(uint16_t)(r->preamble_len + 1u + dw1000_sfd_symbols(r->data_rate_kbps) - pac);
	t->drx_tune4h = r->preamble_len == 64 ? 0x0010u : 0x0028u; /* §7.2.40.10 */
	t->rf_rxctrlh = c->rf_rxctrlh;
	t->rf_txctrl = c->rf_txctrl;   /* §2.5.5.7 */
	t->tc_pgdelay = c->tc_pgdelay; /* §2.5.5.8 */
	t->fs_pllcfg = c->fs_pllcfg;
	t->fs_plltune = c->fs_plltune;           /* §2.5.5.9 */
	t->lde_cfg1 = 0x6Du;                     /* §2.5.5.4: NTM 13, PMULT 3 */
	t->lde_cfg2 = prf64 ? 0x0607u : 0x1607u; /* §2.5.5.5 */
	t->lde_repc = lde_repc[r->preamble_code];
	if (r->data_rate_kbps == 110) {
		t->lde_repc = (uint16_t)(t->lde_repc >> 3); /* §7.2.47: divided by 8 at 110 kb/s */
	}
	if (r->tx_power != 0) {
		t->tx_power = r->tx_power;
	} else {
		t->tx_power = r->smart_power ? c->power_smart[prf64] : c->power_manual[prf64];
	}
	return 0;
}

/* One chip at 499.2 MHz is 1e12 / 499.2e6 ps = 1e7 / 4992 ps. */
static int64_t chips_to_ps(int64_t chips)
{
	return (chips * 10000000 + 2496) / 4992;
}

void dw1000_frame_timing(const struct dw1000_radio *r, size_t len, struct dw1000_frame_timing *t)
{
	const int64_t psym_chips = r->prf_mhz == 64 ? 508 : 496;
	const int64_t nsym = (int64_t)r->preamble_len + dw1000_sfd_symbols(r->data_rate_kbps);
	const int64_t phr_bit_chips = r->data_rate_kbps == 110 ? 4096 : 512;
	int64_t data_bit_chips = 64;
	const int64_t bits = (int64_t)len * 8;
	const int64_t rs_blocks = (bits + 329) / 330;

	if (r->data_rate_kbps == 850) {
		data_bit_chips = 512;
	} else if (r->data_rate_kbps == 110) {
		data_bit_chips = 4096;
	}
	t->shr_ps = chips_to_ps(nsym * psym_chips);
	t->phr_ps = chips_to_ps(21 * phr_bit_chips);
	t->data_ps = chips_to_ps((bits + 48 * rs_blocks) * data_bit_chips);
	t->total_ps = t->shr_ps + t->phr_ps + t->data_ps;
}
