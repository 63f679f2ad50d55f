/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * Register-level DW1000 model. See dw1000_model.h for what it models; section numbers below
 * are the DW1000 User Manual's.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dw1000_model.h"
#include "dw1000_tune.h"
#include "sim_channel.h"
#include "twr_bias.h"
#include "twr_time.h"

#define TICKS_PER_PS 0.0638976 /* 63.8976 GHz */
#define PS_PER_TICK  (1.0 / TICKS_PER_PS)
#define TWO_PI       6.283185307179586
#define SLOW_SPI_HZ  3000000u

/* ---------------------------------------------------------------------------------------- */
/* Registers                                                                                 */

static uint64_t get_le(const uint8_t *b, size_t n)
{
	uint64_t v = 0;

	for (size_t i = n; i-- > 0;) {
		v = (v << 8) | b[i];
	}
	return v;
}

static void put_le(uint8_t *b, uint64_t v, size_t n)
{
	for (size_t i = 0; i < n; i++) {
		b[i] = (uint8_t)(v >> (8 * i));
	}
}

static uint64_t reg_get(const struct dw1000_model *m, enum dw1000_reg r)
{
	size_t n = dw1000_regs[r].len;

	return get_le(m->mem[r], n > 8 ? 8 : n);
}

static void reg_set(struct dw1000_model *m, enum dw1000_reg r, uint64_t v)
{
	size_t n = dw1000_regs[r].len;

	put_le(m->mem[r], v, n > 8 ? 8 : n);
}

const uint8_t *dw1000_model_reg(const struct dw1000_model *m, enum dw1000_reg r)
{
	return m->mem[r];
}

static void violation(struct dw1000_model *m, const char *what, int row)
{
	m->stats.violations++;
	snprintf(m->last_violation, sizeof(m->last_violation), "%s %s", what,
		 row >= 0 ? dw1000_regs[row].name : "(undocumented)");
}

static void regs_reset(struct dw1000_model *m)
{
	for (int r = 0; r < DW1000_REG_COUNT; r++) {
		memset(m->mem[r], 0, dw1000_regs[r].len);
		if (dw1000_regs[r].len <= 8) {
			reg_set(m, (enum dw1000_reg)r, dw1000_regs[r].reset);
		}
	}
}

/* ---------------------------------------------------------------------------------------- */
/* Clock                                                                                     */

double dw1000_model_ppm(const struct dw1000_model *m, int64_t t_ps)
{
	double period_ps = m->p.drift_period_s * 1e12;

	if (m->p.drift_ppm == 0.0 || period_ps <= 0.0) {
		return m->p.ppm;
	}
	return m->p.ppm +
	       m->p.drift_ppm * sin(TWO_PI * (double)t_ps / period_ps + m->p.drift_phase);
}

/* Integral of the clock rate from 0 to t [ticks], with rate = nominal * (1 + ppm(t) 1e-6). */
static double ticks_since_epoch(const struct dw1000_model *m, int64_t t_ps)
{
	double t = (double)t_ps;
	double drift = 0.0;
	double period_ps = m->p.drift_period_s * 1e12;

	if (m->p.drift_ppm != 0.0 && period_ps > 0.0) {
		drift = -m->p.drift_ppm * period_ps / TWO_PI *
			(cos(TWO_PI * t / period_ps + m->p.drift_phase) - cos(m->p.drift_phase));
	}
	return TICKS_PER_PS * (t + 1e-6 * (m->p.ppm * t + drift));
}

double dw1000_model_ticks(const struct dw1000_model *m, int64_t t_ps)
{
	return ticks_since_epoch(m, t_ps) - ticks_since_epoch(m, m->t_zero_ps);
}

/* The time at which the unwrapped tick count reaches @p ticks (Newton on a monotonic map). */
static int64_t time_of_ticks(const struct dw1000_model *m, double ticks, int64_t hint_ps)
{
	double t = (double)hint_ps;

	for (int i = 0; i < 4; i++) {
		double rate = TICKS_PER_PS * (1.0 + 1e-6 * dw1000_model_ppm(m, (int64_t)t));
		double err = dw1000_model_ticks(m, (int64_t)llround(t)) - ticks;

		t -= err / rate;
	}
	return (int64_t)llround(t);
}

static uint64_t ticks40(double ticks)
{
	return (uint64_t)llround(floor(ticks)) & TWR_TS_MASK;
}

/* ---------------------------------------------------------------------------------------- */
/* IRQ                                                                                       */

static void irq_update(struct dw1000_model *m, int64_t t_ps)
{
	uint64_t st = reg_get(m, DW1000_SYS_STATUS);
	uint32_t mask = (uint32_t)reg_get(m, DW1000_SYS_MASK);
	bool active = !m->reset_held && ((uint32_t)st & mask & ~1u) != 0;

	st = active ? (st | DW1000_SYS_STATUS_IRQS) : (st & ~DW1000_SYS_STATUS_IRQS);
	reg_set(m, DW1000_SYS_STATUS, st);
	/* HIRQ_POL (SYS_CFG bit 9): 1 = active high, the reset value. */
	bool pol_high = (reg_get(m, DW1000_SYS_CFG) & DW1000_SYS_CFG_HIRQ_POL) != 0;
	bool level = m->reset_held ? false : (pol_high ? active : !active);

	if (level != m->irq_level) {
		m->irq_level = level;
		if (m->irq_fn != NULL) {
			m->irq_fn(m->irq_obj, level, t_ps);
		}
	}
}

static void status_set(struct dw1000_model *m, uint64_t bits, int64_t t_ps)
{
	reg_set(m, DW1000_SYS_STATUS, reg_get(m, DW1000_SYS_STATUS) | bits);
	irq_update(m, t_ps);
}

bool dw1000_model_irq(const struct dw1000_model *m)
{
	return m->irq_level;
}

void dw1000_model_set_irq(struct dw1000_model *m, void (*fn)(void *obj, bool level, int64_t t_ps),
			  void *obj)
{
	m->irq_fn = fn;
	m->irq_obj = obj;
}

/* ---------------------------------------------------------------------------------------- */
/* Power, clocks, reset                                                                      */

static uint8_t sysclks(const struct dw1000_model *m)
{
	return (uint8_t)(m->mem[DW1000_PMSC_CTRL0][0] & DW1000_PMSC_CTRL0_SYSCLKS_MASK);
}

static bool in_init(const struct dw1000_model *m, int64_t t_ps)
{
	return t_ps < m->t_release_ps + (int64_t)(m->p.init_us * SIM_PS_PER_US);
}

static bool pll_locked(const struct dw1000_model *m, int64_t t_ps)
{
	return !m->reset_held &&
	       t_ps >= m->t_release_ps +
			       (int64_t)((m->p.init_us + m->p.pll_lock_us) * SIM_PS_PER_US);
}

/* SPI above 3 MHz needs the 125 MHz system clock: not in INIT, not forced to XTI, PLL locked. */
static bool fast_spi_ok(const struct dw1000_model *m, int64_t t_ps)
{
	return !in_init(m, t_ps) && sysclks(m) != DW1000_PMSC_CTRL0_SYSCLKS_XTI &&
	       pll_locked(m, t_ps);
}

static void abort_activity(struct dw1000_model *m)
{
	m->act = DW1000_MODEL_IDLE;
	m->gen++;
	m->rx_locked = -1;
	m->rx_corrupt = false;
}

static void chip_restart(struct dw1000_model *m, int64_t t_ps)
{
	regs_reset(m);
	abort_activity(m);
	m->t_release_ps = t_ps;
	m->t_zero_ps = t_ps;
	m->cplock_reported = false;
	m->lde_loaded = false;
	m->lde_loading = false;
	m->rx_wedged = false;
	m->stats.resets++;
}

/* Time-driven state, brought up to date before every access. */
static void advance(struct dw1000_model *m, int64_t t_ps)
{
	if (!m->cplock_reported && pll_locked(m, t_ps)) {
		m->cplock_reported = true;
		status_set(m, DW1000_SYS_STATUS_CPLOCK, t_ps);
	}
}

void dw1000_model_reset_line(struct dw1000_model *m, int64_t t_ps, bool asserted)
{
	if (asserted) {
		if (!m->reset_held) {
			m->reset_held = true;
			chip_restart(m, t_ps);
			irq_update(m, t_ps);
		}
		return;
	}
	if (m->reset_held) {
		m->reset_held = false;
		m->t_release_ps = t_ps;
		m->t_zero_ps = t_ps;
		irq_update(m, t_ps);
	}
}

void dw1000_model_brownout(struct dw1000_model *m, int64_t t_ps)
{
	chip_restart(m, t_ps);
	irq_update(m, t_ps);
}

/* ---------------------------------------------------------------------------------------- */
/* PHY settings from the registers                                                           */

static uint16_t preamble_of(uint32_t psr_pe)
{
	static const uint16_t table[16] = {0, 64,  1024, 4096, 0, 128, 1536, 0,
					   0, 256, 2048, 0,    0, 512, 0,    0};

	return table[psr_pe & 0xFu];
}

static uint16_t rate_of(uint32_t br)
{
	return br == 0 ? 110 : (br == 1 ? 850 : 6800);
}

/* TX_POWER octet: bits 7:5 coarse DA gain (000 = 15 dB ... 110 = 0 dB, 111 = off) in 2.5 dB
 * steps, bits 4:0 mixer gain in 0.5 dB steps (§7.2.31.1). */
static double power_gain_db(uint8_t v)
{
	unsigned coarse = v >> 5;

	if (coarse == 7) {
		return -100.0;
	}
	return 15.0 - 2.5 * coarse + 0.5 * (v & 0x1F);
}

static uint8_t power_octet(const struct dw1000_model *m, uint32_t txp, double frame_us)
{
	bool smart = !(reg_get(m, DW1000_SYS_CFG) & DW1000_SYS_CFG_DIS_STXP);

	if (!smart) {
		return (uint8_t)(txp >> 16); /* TXPOWSD: SHR and data */
	}
	if (frame_us < 125.0) {
		return (uint8_t)(txp >> 24);
	}
	if (frame_us < 250.0) {
		return (uint8_t)(txp >> 16);
	}
	if (frame_us < 500.0) {
		return (uint8_t)(txp >> 8);
	}
	return (uint8_t)txp;
}

/* Output power: the manual's reference TX_POWER value for the channel and PRF radiates at the
 * regulatory -41.3 dBm/MHz, i.e. -14.3 dBm over 500 MHz (-11.8 dBm over 900 MHz); other
 * settings move it by their gain difference. */
static double tx_dbm(const struct dw1000_model *m, const struct dw1000_radio *r, double frame_us)
{
	struct dw1000_radio ref = *r;
	struct dw1000_tuning t;

	ref.tx_power = 0;
	if (dw1000_tuning_for(&ref, &t) != 0) {
		return -100.0;
	}
	uint32_t cur = (uint32_t)reg_get(m, DW1000_TX_POWER);
	double base = (r->channel == 4 || r->channel == 7) ? -11.8 : -14.3;

	return base + power_gain_db(power_octet(m, cur, frame_us)) -
	       power_gain_db(power_octet(m, t.tx_power, frame_us));
}

static void radio_from_tx_regs(const struct dw1000_model *m, struct dw1000_radio *r, uint16_t *flen,
			       bool *rng)
{
	uint64_t fc = reg_get(m, DW1000_TX_FCTRL);
	uint32_t cc = (uint32_t)reg_get(m, DW1000_CHAN_CTRL);

	memset(r, 0, sizeof(*r));
	r->channel = (uint8_t)(cc & 0xF);
	r->prf_mhz = ((fc >> DW1000_TX_FCTRL_TXPRF_SHIFT) & 3) == 2 ? 64 : 16;
	r->preamble_len = preamble_of((uint32_t)(fc >> DW1000_TX_FCTRL_TXPSR_SHIFT));
	r->preamble_code = (uint8_t)((cc >> DW1000_CHAN_CTRL_TX_PCODE_SHIFT) & 0x1F);
	r->data_rate_kbps = rate_of((uint32_t)(fc >> DW1000_TX_FCTRL_TXBR_SHIFT) & 3);
	*flen = (uint16_t)(fc & 0x3FF);
	*rng = (fc & DW1000_TX_FCTRL_TR) != 0;
}

/* Do the TX-side tuning registers match the channel? (§2.5.5.7-9) */
static bool tx_tuned(const struct dw1000_model *m, const struct dw1000_radio *r)
{
	struct dw1000_tuning t;

	if (dw1000_tuning_for(r, &t) != 0) {
		return false;
	}
	return reg_get(m, DW1000_RF_TXCTRL) == t.rf_txctrl &&
	       reg_get(m, DW1000_TC_PGDELAY) == t.tc_pgdelay &&
	       reg_get(m, DW1000_FS_PLLCFG) == t.fs_pllcfg &&
	       reg_get(m, DW1000_FS_PLLTUNE) == t.fs_plltune;
}

/* Receiver registers right for a frame sent with @p r? Returns the status bit the receiver
 * reports when not (0 when right). */
static uint64_t rx_tuning_error(const struct dw1000_model *m, const struct dw1000_radio *r)
{
	struct dw1000_tuning t;
	struct dw1000_radio rr = *r;

	rr.tx_power = 0;
	if (dw1000_tuning_for(&rr, &t) != 0) {
		return DW1000_SYS_STATUS_RXPHE;
	}
	bool m110 = (reg_get(m, DW1000_SYS_CFG) & DW1000_SYS_CFG_RXM110K) != 0;

	if (m110 != (r->data_rate_kbps == 110)) {
		return DW1000_SYS_STATUS_RXPHE;
	}
	if (reg_get(m, DW1000_DRX_TUNE0B) != t.drx_tune0b ||
	    reg_get(m, DW1000_DRX_TUNE1A) != t.drx_tune1a ||
	    reg_get(m, DW1000_DRX_TUNE1B) != t.drx_tune1b ||
	    reg_get(m, DW1000_DRX_TUNE2) != t.drx_tune2 ||
	    reg_get(m, DW1000_DRX_SFDTOC) != t.drx_sfdtoc ||
	    reg_get(m, DW1000_DRX_TUNE4H) != t.drx_tune4h ||
	    reg_get(m, DW1000_AGC_TUNE1) != t.agc_tune1 ||
	    reg_get(m, DW1000_AGC_TUNE2) != t.agc_tune2 ||
	    reg_get(m, DW1000_AGC_TUNE3) != t.agc_tune3 ||
	    reg_get(m, DW1000_RF_RXCTRLH) != t.rf_rxctrlh ||
	    reg_get(m, DW1000_FS_PLLCFG) != t.fs_pllcfg ||
	    reg_get(m, DW1000_FS_PLLTUNE) != t.fs_plltune ||
	    reg_get(m, DW1000_LDE_CFG1) != t.lde_cfg1 ||
	    reg_get(m, DW1000_LDE_CFG2) != t.lde_cfg2 ||
	    reg_get(m, DW1000_LDE_REPC) != t.lde_repc) {
		return DW1000_SYS_STATUS_RXSFDTO;
	}
	return 0;
}

/* Would this receiver's channel, PRF and preamble code pick the frame up at all? */
static bool rx_compatible(const struct dw1000_model *m, const struct sim_tx *tx)
{
	uint32_t cc = (uint32_t)reg_get(m, DW1000_CHAN_CTRL);
	unsigned ch = (cc >> DW1000_CHAN_CTRL_RX_CHAN_SHIFT) & 0xF;
	unsigned prf = (cc >> DW1000_CHAN_CTRL_RXPRF_SHIFT) & 3;
	unsigned code = (cc >> DW1000_CHAN_CTRL_RX_PCODE_SHIFT) & 0x1F;

	return ch == tx->channel && prf == (tx->prf_mhz == 64 ? 2u : 1u) && code == tx->pcode;
}

/* 802.15.4 FCS: CRC-16/KERMIT (poly 0x1021 reflected, init 0), low octet first. */
static uint16_t fcs16(const uint8_t *p, size_t n)
{
	uint16_t crc = 0;

	for (size_t i = 0; i < n; i++) {
		crc ^= p[i];
		for (int b = 0; b < 8; b++) {
			crc = (crc & 1) ? (uint16_t)((crc >> 1) ^ 0x8408u) : (uint16_t)(crc >> 1);
		}
	}
	return crc;
}

/* ---------------------------------------------------------------------------------------- */
/* Events on the scheduler                                                                   */

enum {
	EV_TX_START,
	EV_TX_END,
	EV_RX_TIMEOUT,
	EV_RX_SPURIOUS,
	EV_RX_END
};

static uint64_t ev_arg(unsigned kind, uint64_t gen, unsigned idx)
{
	return ((uint64_t)kind << 60) | ((uint64_t)(idx & 0xFF) << 48) | (gen & 0xFFFFFFFFFFFFull);
}

static void model_event(void *obj, uint64_t arg, int64_t t_ps);

static void schedule(struct dw1000_model *m, int64_t t_ps, unsigned kind, unsigned idx)
{
	if (sim_sched_at(m->sched, t_ps, model_event, m, ev_arg(kind, m->gen, idx)) != 0) {
		abort(); /* out of memory in a simulation: nothing sensible to do */
	}
}

static void rx_try_lock(struct dw1000_model *m, int64_t t_ps);

static void rx_start(struct dw1000_model *m, int64_t t_ps)
{
	abort_activity(m);
	m->act = DW1000_MODEL_RX;
	uint64_t cfg = reg_get(m, DW1000_SYS_CFG);
	uint16_t fwto = (uint16_t)reg_get(m, DW1000_RX_FWTO);

	if ((cfg & DW1000_SYS_CFG_RXWTOE) && fwto != 0) {
		/* §7.2.13: units of 512 / 499.2 MHz. */
		schedule(m, t_ps + (int64_t)((double)fwto * 512.0 / 499.2e6 * 1e12), EV_RX_TIMEOUT,
			 0);
	}
	if (m->fault.rx_error_rate_hz > 0.0) {
		double u = sim_rng_uniform(&m->rng);
		double dt_s = -log(1.0 - u) / m->fault.rx_error_rate_hz;

		schedule(m, t_ps + (int64_t)(dt_s * 1e12), EV_RX_SPURIOUS, 0);
	}
	rx_try_lock(m, t_ps);
}

static void tx_end(struct dw1000_model *m, int64_t t_ps)
{
	uint8_t *tt = m->mem[DW1000_TX_TIME];

	put_le(tt, m->tx_stamp, 5);
	put_le(tt + 5, m->tx_raw, 5);
	m->act = DW1000_MODEL_IDLE;
	m->stats.tx_frames++;
	status_set(m, DW1000_SYS_STATUS_ALL_TX, t_ps);
	if (m->tx_wait4resp) {
		/* WAIT4RESP: receiver on at the end of the frame. The W4R_TIM turnaround delay
		 * (ACK_RESP_T, §7.2.28) is not modelled; the firmware leaves it at 0. */
		rx_start(m, t_ps);
	}
}

static void rx_error(struct dw1000_model *m, uint64_t bit, int64_t t_ps)
{
	m->act = DW1000_MODEL_IDLE;
	m->rx_locked = -1;
	m->rx_corrupt = false;
	m->rx_wedged = true; /* deaf until the host soft-resets the receiver */
	m->stats.rx_errors++;
	status_set(m, DW1000_SYS_STATUS_RXPRD | bit, t_ps);
}

static uint64_t random_rx_error(struct dw1000_model *m)
{
	static const uint64_t bits[] = {DW1000_SYS_STATUS_RXPHE, DW1000_SYS_STATUS_RXRFSL,
					DW1000_SYS_STATUS_RXSFDTO, DW1000_SYS_STATUS_RXFCE};

	return bits[sim_rng_u64(&m->rng) % 4];
}

/* Fill the RX registers for a good frame (§7.2.18-7.2.23, §7.2.40.11, §4.7). */
static void rx_complete(struct dw1000_model *m, const struct sim_arrival *a, int64_t t_ps)
{
	const struct sim_tx *tx = &a->tx;
	const double A = tx->prf_mhz == 64 ? 121.74 : 113.77;
	uint16_t n = (uint16_t)(tx->preamble_len > 16 ? tx->preamble_len - 8 : tx->preamble_len);

	if (n > 4095) {
		n = 4095;
	}
	/* RX_STAMP: RMARKER at the digital receiver, minus LDE_RXANTD, plus the level bias. */
	double bias_m = twr_bias_mm(tx->channel, tx->prf_mhz, (float)a->rx_dbm) / 1000.0;
	int64_t t_dig = a->t_rmarker_ps + (int64_t)llround(m->p.rx_antenna_ps);
	double raw = dw1000_model_ticks(m, t_dig);
	double adj = raw + bias_m / TWR_TICK_M - (double)reg_get(m, DW1000_LDE_RXANTD);

	memcpy(m->mem[DW1000_RX_BUFFER], tx->bytes, tx->len);
	uint32_t finfo =
		(uint32_t)(tx->len & 0x3FF) |
		((uint32_t)(tx->rate_kbps == 110 ? 0 : (tx->rate_kbps == 850 ? 1 : 2)) << 13) |
		(tx->ranging_bit ? (1u << 15) : 0u) |
		((uint32_t)(tx->prf_mhz == 64 ? 2 : 1) << 16) | ((uint32_t)n << 20);

	reg_set(m, DW1000_RX_FINFO, finfo);
	/* Power registers such that §4.7.2 / §4.7.1 give back rx_dbm and fp_dbm. */
	double n2 = (double)n * n;
	double c = pow(10.0, (a->rx_dbm + A) / 10.0) * n2 / 131072.0;
	double f2 = pow(10.0, (a->fp_dbm + A) / 10.0) * n2 / 3.0;
	double f = sqrt(f2);
	uint16_t cir = (uint16_t)(c > 65535.0 ? 65535 : (c < 1.0 ? 1 : llround(c)));
	uint16_t fp = (uint16_t)(f > 65535.0 ? 65535 : (f < 1.0 ? 1 : llround(f)));
	uint8_t *q = m->mem[DW1000_RX_FQUAL];

	put_le(q, 40, 2);      /* STD_NOISE */
	put_le(q + 2, fp, 2);  /* FP_AMPL2 */
	put_le(q + 4, fp, 2);  /* FP_AMPL3 */
	put_le(q + 6, cir, 2); /* CIR_PWR */
	uint8_t *rt = m->mem[DW1000_RX_TIME];

	if (m->lde_loaded) {
		put_le(rt, ticks40(adj + 0.5), 5);
	} else {
		/* No LDE: only the coarse timestamp exists; LDEERR is flagged below. */
		put_le(rt, ticks40(raw) & ~UINT64_C(0x1FF), 5);
	}
	put_le(rt + 5, 745u << 6, 2); /* FP_INDEX, 10.6 fixed point */
	put_le(rt + 7, fp, 2);        /* FP_AMPL1 */
	put_le(rt + 9, ticks40(raw) & ~UINT64_C(0x1FF), 5);
	/* Carrier integrator: -(remote - local) ppm * fc / (998.4e6 / 2 / N / 2^17) (§7.2.40.11). */
	double rel_ppm = tx->ppm - dw1000_model_ppm(m, t_dig);

	if (m->p.car_noise_ppm > 0.0) {
		rel_ppm += m->p.car_noise_ppm * sim_rng_normal(&m->rng);
	}
	double nn = tx->rate_kbps == 110 ? 8192.0 : 1024.0;
	double hz_per_lsb = 998.4e6 / 2.0 / nn / 131072.0;
	long car = lround(-rel_ppm * 1e-6 * dw1000_channel_hz(tx->channel) / hz_per_lsb);

	put_le(m->mem[DW1000_DRX_CAR_INT], (uint64_t)car & 0x1FFFFFu, 3);
	reg_set(m, DW1000_RXPACC_NOSAT, n);
	uint32_t ttcki = tx->prf_mhz == 64 ? 0x01FC0000u : 0x01F00000u;

	reg_set(m, DW1000_RX_TTCKI, ttcki);
	put_le(m->mem[DW1000_RX_TTCKO], (uint64_t)lround(rel_ppm * 1e-6 * ttcki) & 0x7FFFFu, 3);
	m->act = DW1000_MODEL_IDLE;
	m->rx_locked = -1;
	m->stats.rx_good++;
	uint64_t bits = DW1000_SYS_STATUS_ALL_RX_GOOD;

	if (!m->lde_loaded) {
		bits = (bits & ~DW1000_SYS_STATUS_LDEDONE) | DW1000_SYS_STATUS_LDEERR;
		m->rx_wedged = true;
		m->stats.rx_errors++;
	}
	status_set(m, bits, t_ps);
}

static void rx_end(struct dw1000_model *m, unsigned idx, int64_t t_ps)
{
	struct dw1000_model_inflight *f = &m->inflight[idx];

	f->ended = true;
	if (m->act == DW1000_MODEL_RX && m->rx_locked == (int)idx) {
		struct dw1000_radio r = {.channel = f->a.tx.channel,
					 .prf_mhz = f->a.tx.prf_mhz,
					 .preamble_len = f->a.tx.preamble_len,
					 .preamble_code = f->a.tx.pcode,
					 .data_rate_kbps = f->a.tx.rate_kbps};
		uint64_t tune_err = rx_tuning_error(m, &r);

		if (m->rx_corrupt) {
			rx_error(m, DW1000_SYS_STATUS_RXFCE, t_ps);
		} else if (tune_err != 0) {
			rx_error(m, tune_err, t_ps);
		} else if (m->fault.rx_error_prob > 0.0 &&
			   sim_rng_uniform(&m->rng) < m->fault.rx_error_prob) {
			m->stats.rx_injected++;
			rx_error(m, random_rx_error(m), t_ps);
		} else {
			rx_complete(m, &f->a, t_ps);
		}
	}
	f->used = false;
}

static double preamble_symbol_ps(uint8_t prf_mhz)
{
	return (prf_mhz == 64 ? 508.0 : 496.0) * 1e12 / 499.2e6;
}

static double capture_db(const struct dw1000_model *m)
{
	return m->air != NULL ? m->air->p.capture_db : 6.0;
}

/* Lock on the best in-flight frame the receiver can still acquire at t. */
static void rx_try_lock(struct dw1000_model *m, int64_t t_ps)
{
	if (m->act != DW1000_MODEL_RX || m->rx_locked >= 0) {
		return;
	}
	int best = -1;

	for (int i = 0; i < DW1000_MODEL_INFLIGHT; i++) {
		const struct dw1000_model_inflight *f = &m->inflight[i];

		if (!f->used || f->ended || !rx_compatible(m, &f->a.tx) || !f->a.detectable) {
			continue;
		}
		double sym = preamble_symbol_ps(f->a.tx.prf_mhz);
		double acq = m->p.min_acq_symbols < f->a.tx.preamble_len / 2.0
				     ? m->p.min_acq_symbols
				     : f->a.tx.preamble_len / 2.0;
		double latest = (double)f->a.t_start_ps + (f->a.tx.preamble_len - acq) * sym;

		if ((double)t_ps > latest) {
			continue;
		}
		if (best < 0 || f->a.rx_dbm > m->inflight[best].a.rx_dbm) {
			best = i;
		}
	}
	if (best < 0) {
		return;
	}
	if (m->rx_wedged) {
		m->stats.rx_missed_wedged++;
		return;
	}
	m->rx_locked = best;
	m->rx_corrupt = false;
	/* Another compatible frame on the air now, not much weaker, spoils it. */
	for (int i = 0; i < DW1000_MODEL_INFLIGHT; i++) {
		const struct dw1000_model_inflight *f = &m->inflight[i];

		if (i != best && f->used && !f->ended && rx_compatible(m, &f->a.tx) &&
		    f->a.tx.tx_node != m->inflight[best].a.tx.tx_node &&
		    f->a.rx_dbm > m->inflight[best].a.rx_dbm - capture_db(m)) {
			m->rx_corrupt = true;
		}
	}
}

void dw1000_model_arrival(struct dw1000_model *m, const struct sim_arrival *a)
{
	int slot = -1;

	for (int i = 0; i < DW1000_MODEL_INFLIGHT; i++) {
		if (!m->inflight[i].used) {
			slot = i;
			break;
		}
	}
	if (slot < 0) {
		return; /* more simultaneous frames than any real scene has: ignore the newest */
	}
	struct dw1000_model_inflight *f = &m->inflight[slot];

	f->used = true;
	f->ended = false;
	f->gen = ++m->frame_seq;
	f->a = *a;
	if (sim_sched_at(m->sched, a->t_end_ps, model_event, m,
			 ev_arg(EV_RX_END, f->gen, (unsigned)slot)) != 0) {
		abort();
	}
	if (m->reset_held || m->act != DW1000_MODEL_RX || !rx_compatible(m, &a->tx)) {
		return;
	}
	if (m->rx_locked >= 0) {
		const struct dw1000_model_inflight *cur = &m->inflight[m->rx_locked];

		/* A second frame over the one being received: unless that one is much stronger
		 * (capture), it is lost. */
		if (!m->rx_corrupt && a->tx.tx_node != cur->a.tx.tx_node &&
		    a->rx_dbm > cur->a.rx_dbm - capture_db(m)) {
			m->rx_corrupt = true;
			m->stats.collisions++;
			if (m->air != NULL) {
				sim_channel_note_collision(m->air);
			}
		}
		return;
	}
	rx_try_lock(m, a->t_start_ps);
	if (m->rx_locked >= 0 && m->rx_corrupt) {
		m->stats.collisions++;
		if (m->air != NULL) {
			sim_channel_note_collision(m->air);
		}
	}
}

static void model_event(void *obj, uint64_t arg, int64_t t_ps)
{
	struct dw1000_model *m = obj;
	unsigned kind = (unsigned)(arg >> 60);
	unsigned idx = (unsigned)((arg >> 48) & 0xFF);
	uint64_t gen = arg & 0xFFFFFFFFFFFFull;

	if (kind == EV_RX_END) {
		struct dw1000_model_inflight *f = &m->inflight[idx];

		if (f->used && (f->gen & 0xFFFFFFFFFFFFull) == gen) {
			rx_end(m, idx, t_ps);
		}
		return;
	}
	if (gen != (m->gen & 0xFFFFFFFFFFFFull) || m->reset_held) {
		return; /* cancelled by TRXOFF, a new command or a reset */
	}
	switch (kind) {
	case EV_TX_START:
		if (m->act == DW1000_MODEL_TX_PENDING) {
			m->act = DW1000_MODEL_TX;
			m->tx.ppm = dw1000_model_ppm(m, m->tx.t_rmarker_ps);
			if (m->air != NULL) {
				sim_channel_transmit(m->air, &m->tx);
			}
			schedule(m, m->tx.t_end_ps, EV_TX_END, 0);
		}
		break;
	case EV_TX_END:
		if (m->act == DW1000_MODEL_TX) {
			tx_end(m, t_ps);
		}
		break;
	case EV_RX_TIMEOUT:
		if (m->act == DW1000_MODEL_RX) {
			m->act = DW1000_MODEL_IDLE;
			m->rx_locked = -1;
			m->stats.rx_timeouts++;
			status_set(m, DW1000_SYS_STATUS_RXRFTO, t_ps);
		}
		break;
	case EV_RX_SPURIOUS:
		if (m->act == DW1000_MODEL_RX && m->rx_locked < 0) {
			m->stats.rx_injected++;
			rx_error(m, random_rx_error(m), t_ps);
		}
		break;
	default:
		break;
	}
}

/* ---------------------------------------------------------------------------------------- */
/* Commands                                                                                  */

static void tx_command(struct dw1000_model *m, int64_t t_ps, bool delayed, bool wait4resp)
{
	struct dw1000_radio r;
	uint16_t flen;
	bool rng;
	struct sim_tx *tx = &m->tx;

	if (m->act != DW1000_MODEL_IDLE) {
		/* The transmitter starts from IDLE only: TRXOFF first (§3.1). */
		violation(m, "TX command while not idle:", DW1000_SYS_CTRL);
		return;
	}
	radio_from_tx_regs(m, &r, &flen, &rng);
	if (flen < 2 || flen > SIM_FRAME_MAX || dw1000_radio_check(&r, NULL) != 0) {
		violation(m, "TX with bad TX_FCTRL/CHAN_CTRL:", DW1000_TX_FCTRL);
		return;
	}
	memset(tx, 0, sizeof(*tx));
	tx->frame_id = ++m->frame_seq;
	tx->tx_node = m->node;
	tx->len = flen;
	memcpy(tx->bytes, m->mem[DW1000_TX_BUFFER], (size_t)flen - 2u);
	uint16_t fcs = fcs16(tx->bytes, (size_t)flen - 2u);

	tx->bytes[flen - 2] = (uint8_t)fcs;
	tx->bytes[flen - 1] = (uint8_t)(fcs >> 8);
	tx->channel = r.channel;
	tx->prf_mhz = r.prf_mhz;
	tx->pcode = r.preamble_code;
	tx->preamble_len = r.preamble_len;
	tx->rate_kbps = r.data_rate_kbps;
	tx->ranging_bit = rng;
	tx->tuned = tx_tuned(m, &r);
	struct dw1000_frame_timing ft;

	dw1000_frame_timing(&r, flen, &ft);
	double now_ticks = dw1000_model_ticks(m, t_ps);
	double rm_ticks;

	if (delayed) {
		uint64_t dx = twr_ts_dx(get_le(m->mem[DW1000_DX_TIME], 5));
		uint64_t now40 = ticks40(now_ticks);
		uint64_t delta = (dx - now40) & TWR_TS_MASK;
		double lead_ps = (double)ft.shr_ps + m->p.tx_startup_us * 1e6;

		if (m->fault.late_tx > 0) {
			m->fault.late_tx--;
			delta = (UINT64_C(1) << 40) - 4096; /* as if dx were just behind now */
		}
		if (delta > (UINT64_C(1) << 39)) {
			/* §3.3: more than half a period away means it already passed; the chip would
			 * wait for the counter to come round again (~17 s) and flags HPDWARN. */
			m->stats.tx_late++;
			status_set(m, DW1000_SYS_STATUS_HPDWARN, t_ps);
		} else if ((double)delta * PS_PER_TICK < lead_ps) {
			m->stats.tx_late++;
			status_set(m, DW1000_SYS_STATUS_TXPUTE, t_ps);
			return;
		}
		rm_ticks = floor(now_ticks) + (double)delta;
		m->tx_raw = dx;
	} else {
		/* The transmitter runs on the 125 MHz clock: the RMARKER falls on a 512-tick edge. */
		double earliest =
			now_ticks + (m->p.tx_startup_us * 1e6 + (double)ft.shr_ps) * TICKS_PER_PS;

		rm_ticks = ceil(earliest / 512.0) * 512.0;
		m->tx_raw = ticks40(rm_ticks);
	}
	m->tx_stamp = twr_ts_add(m->tx_raw, (int64_t)reg_get(m, DW1000_TX_ANTD));
	int64_t t_rm_dig = time_of_ticks(m, rm_ticks, t_ps);
	int64_t antd = (int64_t)llround(m->p.tx_antenna_ps);

	tx->t_rmarker_ps = t_rm_dig + antd;
	tx->t_start_ps = tx->t_rmarker_ps - ft.shr_ps;
	tx->t_end_ps = tx->t_start_ps + ft.total_ps;
	tx->tx_dbm = tx_dbm(m, &r, (double)ft.total_ps / 1e6);
	if (!tx->tuned) {
		tx->tx_dbm -=
			40.0; /* mistuned PLL / pulse generator: off-channel, almost nothing */
	}
	m->gen++;
	m->act = DW1000_MODEL_TX_PENDING;
	m->tx_wait4resp = wait4resp;
	schedule(m, tx->t_start_ps > t_ps ? tx->t_start_ps : t_ps, EV_TX_START, 0);
}

static void sys_ctrl_write(struct dw1000_model *m, int64_t t_ps)
{
	uint32_t c = (uint32_t)reg_get(m, DW1000_SYS_CTRL);

	/* Command bits self-clear (§7.2.15); only HRBPT is a toggle we do not model. */
	reg_set(m, DW1000_SYS_CTRL, 0);
	if (c & DW1000_SYS_CTRL_TRXOFF) {
		abort_activity(m);
	}
	if (c & (DW1000_SYS_CTRL_TXSTRT | DW1000_SYS_CTRL_TXDLYS)) {
		tx_command(m, t_ps, (c & DW1000_SYS_CTRL_TXDLYS) != 0,
			   (c & DW1000_SYS_CTRL_WAIT4RESP) != 0);
	} else if (c & DW1000_SYS_CTRL_RXENAB) {
		if (m->act == DW1000_MODEL_TX || m->act == DW1000_MODEL_TX_PENDING) {
			violation(m, "RXENAB while transmitting:", DW1000_SYS_CTRL);
		} else {
			rx_start(m, t_ps);
		}
	}
}

static void pmsc_ctrl0_write(struct dw1000_model *m, int64_t t_ps, uint32_t old)
{
	uint32_t v = (uint32_t)reg_get(m, DW1000_PMSC_CTRL0);

	if (m->lde_loading && (v & 0xFFFFu) != (old & 0xFFFFu)) {
		/* §2.5.5.10: the load needs 150 us with the clocks of 0x0301 before 0x0200. */
		m->lde_loading = false;
		if (t_ps - m->lde_load_ps >= 150 * SIM_PS_PER_US) {
			m->lde_loaded = true;
			m->stats.lde_loads++;
		}
	}
	uint32_t sr = (v & DW1000_PMSC_CTRL0_SOFTRESET_MASK) >> DW1000_PMSC_CTRL0_SOFTRESET_SHIFT;

	if (sr == 0) {
		chip_restart(m, t_ps); /* all soft-reset bits low: whole chip (§7.2.50.1) */
		irq_update(m, t_ps);
		return;
	}
	if (!(sr & 1u)) {
		/* Receiver reset held: the receiver and LDE state start over. */
		if (m->act == DW1000_MODEL_RX) {
			abort_activity(m);
		}
		m->rx_wedged = false;
	}
}

static void otp_ctrl_write(struct dw1000_model *m, int64_t t_ps)
{
	uint16_t c = (uint16_t)reg_get(m, DW1000_OTP_CTRL);

	if (c & DW1000_OTP_CTRL_OTPREAD) {
		uint16_t addr = (uint16_t)(reg_get(m, DW1000_OTP_ADDR) & 0x7FF);
		uint32_t v = addr < DW1000_OTP_WORDS ? m->p.otp[addr] : 0;

		if (sysclks(m) != DW1000_PMSC_CTRL0_SYSCLKS_XTI) {
			v = (uint32_t)sim_rng_u64(&m->rng); /* unreliable off XTI */
		}
		reg_set(m, DW1000_OTP_RDAT, v);
	}
	if (c & DW1000_OTP_CTRL_LDELOAD) {
		if ((reg_get(m, DW1000_PMSC_CTRL0) & 0xFFFFu) == 0x0301u) {
			m->lde_loading = true;
			m->lde_load_ps = t_ps;
		}
	}
	/* OTPREAD and LDELOAD self-clear. */
	reg_set(m, DW1000_OTP_CTRL,
		c & ~(uint16_t)(DW1000_OTP_CTRL_OTPREAD | DW1000_OTP_CTRL_LDELOAD));
}

static void otp_sf_write(struct dw1000_model *m)
{
	uint8_t v = m->mem[DW1000_OTP_SF][0];

	if (v & DW1000_OTP_SF_LDO_KICK) {
		reg_set(m, DW1000_LDOTUNE,
			m->p.otp[DW1000_OTP_LDOTUNE_LO] |
				((uint64_t)(m->p.otp[DW1000_OTP_LDOTUNE_HI] & 0xFF) << 32));
	}
	m->mem[DW1000_OTP_SF][0] = (uint8_t)(v & ~(DW1000_OTP_SF_LDO_KICK | 1u));
}

/* ---------------------------------------------------------------------------------------- */
/* SPI                                                                                       */

static void volatile_refresh(struct dw1000_model *m, int row, int64_t t_ps)
{
	switch (row) {
	case DW1000_SYS_TIME:
		/* 40-bit counter, 512-tick steps (§7.2.6). */
		reg_set(m, DW1000_SYS_TIME,
			ticks40(dw1000_model_ticks(m, t_ps)) & ~UINT64_C(0x1FF));
		break;
	case DW1000_RF_STATUS:
		reg_set(m, DW1000_RF_STATUS, pll_locked(m, t_ps) ? 0xFu : 0u);
		break;
	case DW1000_SYS_STATE:
		reg_set(m, DW1000_SYS_STATE, (uint64_t)m->act);
		break;
	default:
		break;
	}
}

int dw1000_model_spi(struct dw1000_model *m, int64_t t_ps, uint32_t speed_hz, const uint8_t *hdr,
		     size_t hdr_len, const uint8_t *tx, uint8_t *rx, size_t len)
{
	m->stats.spi_transfers++;
	if (rx != NULL) {
		memset(rx, 0, len);
	}
	if (m->reset_held || hdr_len == 0) {
		return 0; /* nobody listening: MISO reads 0 */
	}
	advance(m, t_ps);
	const bool write = (hdr[0] & DW1000_SPI_WRITE) != 0;
	const uint8_t file = hdr[0] & 0x3Fu;
	uint16_t sub = 0;

	if (hdr[0] & DW1000_SPI_SUB) {
		if (hdr_len < 2) {
			violation(m, "header too short", -1);
			return 0;
		}
		sub = hdr[1] & 0x7Fu;
		if (hdr[1] & DW1000_SPI_EXT) {
			if (hdr_len < 3) {
				violation(m, "header too short", -1);
				return 0;
			}
			sub = (uint16_t)(sub | ((uint16_t)hdr[2] << 7));
		}
	}
	if (speed_hz > SLOW_SPI_HZ && !fast_spi_ok(m, t_ps)) {
		/* The SPI clock outruns the XTI-clocked interface: reads are garbage, writes lost. */
		m->stats.garbage_reads++;
		if (rx != NULL) {
			for (size_t i = 0; i < len; i++) {
				rx[i] = (uint8_t)sim_rng_u64(&m->rng);
			}
		}
		return 0;
	}
	if (len == 0) {
		return 0;
	}
	int row = dw1000_reg_find(file, sub, (uint16_t)(len > 0xFFFF ? 0xFFFF : len));

	if (row < 0) {
		violation(m, write ? "write to" : "read of", -1);
		return 0;
	}
	const struct dw1000_reg_desc *d = &dw1000_regs[row];
	const size_t off = (size_t)(sub - d->sub);

	if (!write) {
		if (!(d->access & DW1000_ACC_R)) {
			violation(m, "read of write-only", row);
			return 0;
		}
		volatile_refresh(m, row, t_ps);
		if (rx == NULL) {
			violation(m, "read without a buffer:", row);
			return 0;
		}
		memcpy(rx, m->mem[row] + off, len);
		return 0;
	}
	if (!(d->access & (DW1000_ACC_W | DW1000_ACC_W1C))) {
		violation(m, "write to read-only", row);
		return 0;
	}
	if (d->access & DW1000_ACC_W1C) {
		/* SYS_STATUS: 1 clears, except the read-only bits (IRQS, buffer pointers). */
		uint8_t ro[5];

		put_le(ro, DW1000_SYS_STATUS_RO_MASK, 5);
		for (size_t i = 0; i < len; i++) {
			m->mem[row][off + i] &= (uint8_t) ~(tx[i] & ~ro[off + i]);
		}
		irq_update(m, t_ps);
		return 0;
	}
	uint32_t old = (uint32_t)(d->len >= 4 ? get_le(m->mem[row], 4) : 0);

	memcpy(m->mem[row] + off, tx, len);
	switch (row) {
	case DW1000_SYS_CTRL:
		sys_ctrl_write(m, t_ps);
		break;
	case DW1000_SYS_MASK:
	case DW1000_SYS_CFG:
		irq_update(m, t_ps);
		break;
	case DW1000_PMSC_CTRL0:
		pmsc_ctrl0_write(m, t_ps, old);
		break;
	case DW1000_OTP_CTRL:
		otp_ctrl_write(m, t_ps);
		break;
	case DW1000_OTP_SF:
		otp_sf_write(m);
		break;
	default:
		break;
	}
	return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* Life cycle                                                                                */

void dw1000_model_params_default(struct dw1000_model_params *p)
{
	memset(p, 0, sizeof(*p));
	p->ppm = 0.0;
	p->drift_ppm = 0.0;
	p->drift_period_s = 60.0;
	/* DWM1000 modules calibrate at ~16436 ticks per side (Decawave's examples). */
	p->tx_antenna_ps = 16436.0 * PS_PER_TICK;
	p->rx_antenna_ps = 16436.0 * PS_PER_TICK;
	p->otp[DW1000_OTP_LDOTUNE_LO] = 0x28282828u;
	p->otp[DW1000_OTP_LDOTUNE_HI] = 0x28u;
	p->otp[DW1000_OTP_PART_ID] = 0x1000ABCDu;
	p->otp[DW1000_OTP_LOT_ID] = 0x00004321u;
	p->otp[DW1000_OTP_XTAL_TRIM] = 0x0000010Fu; /* trim 0x0F, OTP revision 1 */
	p->init_us = 1000.0;
	p->pll_lock_us = 5.0;
	p->tx_startup_us = 10.0;
	p->min_acq_symbols = 32.0;
	p->car_noise_ppm = 0.0;
	p->seed = 1;
}

int dw1000_model_init(struct dw1000_model *m, const struct dw1000_model_params *p,
		      struct sim_sched *sched, struct sim_channel *air, int node)
{
	size_t total = 0;

	memset(m, 0, sizeof(*m));
	for (int r = 0; r < DW1000_REG_COUNT; r++) {
		total += dw1000_regs[r].len;
	}
	m->mem_block = calloc(1, total);
	if (m->mem_block == NULL) {
		return -ENOMEM;
	}
	uint8_t *b = m->mem_block;

	for (int r = 0; r < DW1000_REG_COUNT; r++) {
		m->mem[r] = b;
		b += dw1000_regs[r].len;
	}
	m->p = *p;
	m->sched = sched;
	m->air = air;
	m->node = node;
	m->rx_locked = -1;
	sim_rng_seed(&m->rng, p->seed);
	regs_reset(m);
	/* Powered with RSTn held low by the board until the host releases it. */
	m->reset_held = true;
	return 0;
}

void dw1000_model_free(struct dw1000_model *m)
{
	free(m->mem_block);
	m->mem_block = NULL;
}
