/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * DW1000 driver. Sequences follow the DW1000 User Manual (v2.x); each step names its section.
 */
#include <assert.h>
#include <errno.h>
#include <math.h>
#include <string.h>

#include "dw1000.h"
#include "twr_time.h"

#define SLOW_DEFAULT_HZ 2000000u
#define FAST_DEFAULT_HZ 20000000u

/* Bring-up timing. RSTn needs >= 10 ns low (DW1000 Datasheet); we hold it 1 ms. After release
 * the chip leaves INIT once its crystal runs (Datasheet: ~1.5 ms start-up); we allow 5 ms. */
#define RESET_HOLD_US   1000u
#define RESET_SETTLE_US 5000u
#define LDE_LOAD_US     150u /* User Manual §2.5.5.10 */
#define PLL_LOCK_MAX_US 5000u
#define PLL_POLL_US     50u

/* ---------------------------------------------------------------------------------------- */
/* Little-endian helpers                                                                     */

static uint64_t le_get(const uint8_t *b, size_t n)
{
	uint64_t v = 0;

	for (size_t i = n; i-- > 0;) {
		v = (v << 8) | b[i];
	}
	return v;
}

static void le_put(uint8_t *b, uint64_t v, size_t n)
{
	for (size_t i = 0; i < n; i++) {
		b[i] = (uint8_t)(v >> (8 * i));
	}
}

/* ---------------------------------------------------------------------------------------- */
/* SPI                                                                                       */

/* User Manual §2.2.1.2: 1-, 2- or 3-octet transaction header. */
static size_t spi_header(uint8_t *hdr, bool write, uint8_t file, uint16_t sub)
{
	const uint8_t w = write ? DW1000_SPI_WRITE : 0u;

	if (sub == 0) {
		hdr[0] = (uint8_t)(w | file);
		return 1;
	}
	hdr[0] = (uint8_t)(w | DW1000_SPI_SUB | file);
	if (sub < 0x80u) {
		hdr[1] = (uint8_t)sub;
		return 2;
	}
	hdr[1] = (uint8_t)(DW1000_SPI_EXT | (sub & 0x7Fu));
	hdr[2] = (uint8_t)(sub >> 7);
	return 3;
}

static int spi_io(struct dw1000 *d, bool write, const struct dw1000_reg_desc *r, uint16_t off,
		  const uint8_t *tx, uint8_t *rx, size_t len)
{
	uint8_t hdr[DW1000_SPI_HDR_MAX];
	size_t hlen = spi_header(hdr, write, r->file, (uint16_t)(r->sub + off));
	int ret = d->ops->spi_transfer(d->ctx, d->spi_hz, hdr, hlen, tx, rx, len);

	if (ret != 0) {
		d->stats.spi_errors++;
		return -EIO;
	}
	return 0;
}

int dw1000_read(struct dw1000 *d, enum dw1000_reg reg, uint16_t off, uint8_t *buf, size_t len)
{
	const struct dw1000_reg_desc *r = dw1000_reg(reg);

	assert(len > 0 && (size_t)off + len <= r->len);
	assert(r->access & DW1000_ACC_R);
	return spi_io(d, false, r, off, NULL, buf, len);
}

int dw1000_write(struct dw1000 *d, enum dw1000_reg reg, uint16_t off, const uint8_t *buf,
		 size_t len)
{
	const struct dw1000_reg_desc *r = dw1000_reg(reg);

	assert(len > 0 && (size_t)off + len <= r->len);
	assert(r->access & (DW1000_ACC_W | DW1000_ACC_W1C));
	return spi_io(d, true, r, off, buf, NULL, len);
}

int dw1000_read_reg(struct dw1000 *d, enum dw1000_reg reg, uint64_t *val)
{
	const struct dw1000_reg_desc *r = dw1000_reg(reg);
	uint8_t b[8];

	assert(r->len <= 8);
	int ret = dw1000_read(d, reg, 0, b, r->len);

	if (ret == 0) {
		*val = le_get(b, r->len);
	}
	return ret;
}

int dw1000_write_reg(struct dw1000 *d, enum dw1000_reg reg, uint64_t val)
{
	const struct dw1000_reg_desc *r = dw1000_reg(reg);
	uint8_t b[8];

	assert(r->len <= 8);
	le_put(b, val, r->len);
	return dw1000_write(d, reg, 0, b, r->len);
}

static int write_u8(struct dw1000 *d, enum dw1000_reg reg, uint16_t off, uint8_t v)
{
	return dw1000_write(d, reg, off, &v, 1);
}

static int write_u16(struct dw1000 *d, enum dw1000_reg reg, uint16_t off, uint16_t v)
{
	uint8_t b[2];

	le_put(b, v, 2);
	return dw1000_write(d, reg, off, b, 2);
}

/* ---------------------------------------------------------------------------------------- */
/* Time                                                                                      */

/* A timed sleep through the HAL: irq_wait() with the interrupt mask at zero cannot return
 * early for a chip event; if it does (a spurious wake), we wait again until the deadline. */
static int sleep_us(struct dw1000 *d, uint32_t us)
{
	uint64_t now, deadline;
	int ret = d->ops->time_us(d->ctx, &now);

	if (ret != 0) {
		return ret;
	}
	deadline = now + us;
	while (now < deadline) {
		ret = d->ops->irq_wait(d->ctx, (uint32_t)(deadline - now));
		if (ret != 0 && ret != -ETIMEDOUT && ret != -EINTR) {
			return ret;
		}
		ret = d->ops->time_us(d->ctx, &now);
		if (ret != 0) {
			return ret;
		}
	}
	return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* Bring-up                                                                                  */

static int hard_reset(struct dw1000 *d)
{
	int ret = d->ops->reset_set(d->ctx, true);

	if (ret == 0) {
		ret = sleep_us(d, RESET_HOLD_US);
	}
	/* Release even if the hold failed: never leave the chip in reset, never drive high. */
	int rel = d->ops->reset_set(d->ctx, false);

	if (ret == 0) {
		ret = rel;
	}
	if (ret == 0) {
		ret = sleep_us(d, RESET_SETTLE_US);
	}
	return ret == 0 ? 0 : -EIO;
}

static int check_dev_id(struct dw1000 *d)
{
	uint64_t id;
	int ret = dw1000_read_reg(d, DW1000_DEV_ID, &id);

	if (ret != 0) {
		return ret;
	}
	return id == DW1000_DEVICE_ID ? 0 : -ENODEV;
}

/* PMSC_CTRL0 SYSCLKS: force XTI for OTP and LDE load, back to auto afterwards (the reference
 * driver does the same: OTP reads are only reliable on the XTI clock). */
static int set_sysclks(struct dw1000 *d, uint8_t sysclks)
{
	uint8_t b0;
	int ret = dw1000_read(d, DW1000_PMSC_CTRL0, 0, &b0, 1);

	if (ret != 0) {
		return ret;
	}
	b0 = (uint8_t)((b0 & ~DW1000_PMSC_CTRL0_SYSCLKS_MASK) | sysclks);
	return write_u8(d, DW1000_PMSC_CTRL0, 0, b0);
}

int dw1000_otp_read(struct dw1000 *d, uint16_t addr, uint32_t *val)
{
	uint8_t b[4];
	int ret;

	/* §6.3.3: address, then OTPRDEN|OTPREAD, then clear, then OTP_RDAT. */
	if ((ret = write_u16(d, DW1000_OTP_ADDR, 0, addr)) != 0 ||
	    (ret = write_u16(d, DW1000_OTP_CTRL, 0,
			     DW1000_OTP_CTRL_OTPRDEN | DW1000_OTP_CTRL_OTPREAD)) != 0 ||
	    (ret = write_u16(d, DW1000_OTP_CTRL, 0, 0)) != 0 ||
	    (ret = dw1000_read(d, DW1000_OTP_RDAT, 0, b, 4)) != 0) {
		return ret;
	}
	*val = (uint32_t)le_get(b, 4);
	return 0;
}

static int load_otp_calibration(struct dw1000 *d)
{
	uint32_t ldo, xt;
	int ret;

	/* §2.5.5.11: a non-zero LDOTUNE_CAL in OTP is applied by setting OTP_SF LDO_KICK. */
	if ((ret = dw1000_otp_read(d, DW1000_OTP_LDOTUNE_LO, &ldo)) != 0) {
		return ret;
	}
	d->otp_ldotune = (ldo & 0xFFu) != 0;
	if (d->otp_ldotune && (ret = write_u8(d, DW1000_OTP_SF, 0, DW1000_OTP_SF_LDO_KICK)) != 0) {
		return ret;
	}
	/* §8.1 / §7.2.44.3: crystal trim from OTP word 0x1E bits 4:0; 0 means never trimmed,
	 * use mid-range 0x10. FS_XTALT bits 7:5 must be written 011. */
	if ((ret = dw1000_otp_read(d, DW1000_OTP_XTAL_TRIM, &xt)) != 0) {
		return ret;
	}
	d->xtal_trim = (uint8_t)(xt & DW1000_FS_XTALT_MASK);
	if (d->xtal_trim == 0) {
		d->xtal_trim = DW1000_FS_XTALT_MIDRANGE;
	}
	return write_u8(d, DW1000_FS_XTALT, 0, (uint8_t)(DW1000_FS_XTALT_RESERVED | d->xtal_trim));
}

static int load_lde(struct dw1000 *d)
{
	/* §2.5.5.10: PMSC_CTRL0 = 0x0301, OTP_CTRL = LDELOAD, wait 150 us, PMSC_CTRL0 = 0x0200. */
	int ret = write_u16(d, DW1000_PMSC_CTRL0, 0, 0x0301u);

	if (ret == 0) {
		ret = write_u16(d, DW1000_OTP_CTRL, 0, DW1000_OTP_CTRL_LDELOAD);
	}
	if (ret == 0 && sleep_us(d, LDE_LOAD_US) != 0) {
		ret = -EIO;
	}
	if (ret == 0) {
		ret = write_u16(d, DW1000_PMSC_CTRL0, 0, 0x0200u);
	}
	return ret;
}

static int wait_pll_lock(struct dw1000 *d)
{
	for (uint32_t waited = 0; waited <= PLL_LOCK_MAX_US; waited += PLL_POLL_US) {
		uint8_t s0;
		int ret = dw1000_read(d, DW1000_SYS_STATUS, 0, &s0, 1);

		if (ret != 0) {
			return ret;
		}
		if (s0 & DW1000_SYS_STATUS_CPLOCK) {
			return 0;
		}
		if (sleep_us(d, PLL_POLL_US) != 0) {
			return -EIO;
		}
	}
	return -ETIMEDOUT;
}

static int configure(struct dw1000 *d)
{
	const struct dw1000_tuning *t = &d->tune;
	const struct dw1000_config *c = &d->cfg;
	int ret;

	d->sys_cfg = DW1000_SYS_CFG_HIRQ_POL | DW1000_SYS_CFG_DIS_DRXB | t->sys_cfg_set;
	d->rx_fwto = 0;
	/* One write per register the configuration needs (§2.5.5 and §7.2). */
	struct {
		enum dw1000_reg r;
		uint64_t v;
	} w[] = {
		{DW1000_SYS_MASK, 0},
		{DW1000_SYS_CFG, d->sys_cfg},
		{DW1000_PANADR, ((uint32_t)c->pan_id << 16) | c->short_addr},
		{DW1000_CHAN_CTRL, t->chan_ctrl},
		{DW1000_AGC_TUNE1, t->agc_tune1},
		{DW1000_AGC_TUNE2, t->agc_tune2},
		{DW1000_AGC_TUNE3, t->agc_tune3},
		{DW1000_DRX_TUNE0B, t->drx_tune0b},
		{DW1000_DRX_TUNE1A, t->drx_tune1a},
		{DW1000_DRX_TUNE1B, t->drx_tune1b},
		{DW1000_DRX_TUNE2, t->drx_tune2},
		{DW1000_DRX_SFDTOC, t->drx_sfdtoc},
		{DW1000_DRX_TUNE4H, t->drx_tune4h},
		{DW1000_RF_RXCTRLH, t->rf_rxctrlh},
		{DW1000_RF_TXCTRL, t->rf_txctrl},
		{DW1000_TC_PGDELAY, t->tc_pgdelay},
		{DW1000_FS_PLLCFG, t->fs_pllcfg},
		{DW1000_FS_PLLTUNE, t->fs_plltune},
		{DW1000_LDE_CFG1, t->lde_cfg1},
		{DW1000_LDE_CFG2, t->lde_cfg2},
		{DW1000_LDE_REPC, t->lde_repc},
		{DW1000_TX_POWER, t->tx_power},
		{DW1000_TX_ANTD, c->tx_antenna_delay},
		{DW1000_LDE_RXANTD, c->rx_antenna_delay},
		{DW1000_RX_FWTO, 0},
		{DW1000_SYS_STATUS, 0xFFFFFFFFFFull & ~DW1000_SYS_STATUS_RO_MASK},
	};
	for (size_t i = 0; i < sizeof(w) / sizeof(w[0]); i++) {
		if ((ret = dw1000_write_reg(d, w[i].r, w[i].v)) != 0) {
			return ret;
		}
	}
	uint8_t fc[4];

	le_put(fc, t->tx_fctrl, 4);
	if ((ret = dw1000_write(d, DW1000_TX_FCTRL, 0, fc, 4)) != 0) {
		return ret;
	}
	d->sys_mask = (uint32_t)(DW1000_SYS_STATUS_TXFRS | DW1000_SYS_STATUS_RXFCG |
				 DW1000_SYS_STATUS_ALL_RX_ERR | DW1000_SYS_STATUS_ALL_RX_TO);
	return dw1000_write_reg(d, DW1000_SYS_MASK, d->sys_mask);
}

int dw1000_init(struct dw1000 *d, const struct dw1000_hal_ops *ops, void *ctx,
		const struct dw1000_config *cfg)
{
	struct dw1000_stats keep = d->stats;
	int ret;

	memset(d, 0, sizeof(*d));
	d->stats = keep;
	d->ops = ops;
	d->ctx = ctx;
	d->cfg = *cfg;
	if (d->cfg.spi_slow_hz == 0) {
		d->cfg.spi_slow_hz = SLOW_DEFAULT_HZ;
	}
	if (d->cfg.spi_fast_hz == 0) {
		d->cfg.spi_fast_hz = FAST_DEFAULT_HZ;
	}
	if (d->cfg.spi_slow_hz > DW1000_SPI_SLOW_MAX_HZ ||
	    d->cfg.spi_fast_hz > DW1000_SPI_FAST_MAX_HZ ||
	    dw1000_tuning_for(&d->cfg.radio, &d->tune) != 0) {
		return -EINVAL;
	}
	d->spi_hz = d->cfg.spi_slow_hz;
	if ((ret = hard_reset(d)) != 0) {
		return ret;
	}
	/* §2.3: in INIT the system clock is the 19.2 MHz XTI; SPI must stay <= 3 MHz. */
	if ((ret = check_dev_id(d)) != 0 ||
	    (ret = set_sysclks(d, DW1000_PMSC_CTRL0_SYSCLKS_XTI)) != 0 ||
	    (ret = load_otp_calibration(d)) != 0 || (ret = load_lde(d)) != 0 ||
	    (ret = wait_pll_lock(d)) != 0) {
		return ret;
	}
	/* PLL locked: the system clock is 125 MHz and SPI may run at up to 20 MHz. */
	d->spi_hz = d->cfg.spi_fast_hz;
	if ((ret = check_dev_id(d)) != 0 || (ret = configure(d)) != 0) {
		return ret;
	}
	d->up = true;
	d->stats.inits++;
	return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* TX / RX                                                                                   */

/* RX_FWTO counts units of 512 / 499.2 MHz ~= 1.0256 us (§7.2.13). */
static uint16_t fwto_units(uint32_t us)
{
	uint64_t u = ((uint64_t)us * 4992u + 5119u) / 5120u;

	return u > 0xFFFFu ? 0xFFFFu : (uint16_t)u;
}

static int set_rx_timeout(struct dw1000 *d, uint32_t timeout_us)
{
	uint16_t units = timeout_us == 0 ? 0 : fwto_units(timeout_us);
	uint32_t cfg = units ? (d->sys_cfg | DW1000_SYS_CFG_RXWTOE)
			     : (d->sys_cfg & ~DW1000_SYS_CFG_RXWTOE);
	int ret;

	if (units != 0 && units != d->rx_fwto) {
		if ((ret = write_u16(d, DW1000_RX_FWTO, 0, units)) != 0) {
			return ret;
		}
		d->rx_fwto = units;
	}
	if (cfg != d->sys_cfg) {
		/* RXWTOE is bit 28: only octet 3 changes. */
		if ((ret = write_u8(d, DW1000_SYS_CFG, 3, (uint8_t)(cfg >> 24))) != 0) {
			return ret;
		}
		d->sys_cfg = cfg;
	}
	return 0;
}

int dw1000_trx_off(struct dw1000 *d)
{
	uint8_t st[5];
	int ret = write_u8(d, DW1000_SYS_CTRL, 0, (uint8_t)DW1000_SYS_CTRL_TRXOFF);

	if (ret != 0) {
		return ret;
	}
	/* Clear whatever TX/RX event the aborted operation left (reference driver does the same). */
	le_put(st,
	       DW1000_SYS_STATUS_ALL_TX | DW1000_SYS_STATUS_ALL_RX_GOOD |
		       DW1000_SYS_STATUS_ALL_RX_ERR | DW1000_SYS_STATUS_ALL_RX_TO |
		       DW1000_SYS_STATUS_HPDWARN | DW1000_SYS_STATUS_TXPUTE,
	       5);
	return dw1000_write(d, DW1000_SYS_STATUS, 0, st, 5);
}

int dw1000_rx_reset(struct dw1000 *d)
{
	/* §7.2.50.1 PMSC_CTRL0 SOFTRESET (bits 31:28, active low): clear bit 28 to reset the
	 * receiver, then set it again. Only octet 3 is written. */
	int ret =
		write_u8(d, DW1000_PMSC_CTRL0, 3, (uint8_t)(DW1000_PMSC_CTRL0_SOFTRESET_RX >> 24));

	if (ret == 0) {
		ret = write_u8(d, DW1000_PMSC_CTRL0, 3,
			       (uint8_t)(DW1000_PMSC_CTRL0_SOFTRESET_MASK >> 24));
	}
	if (ret == 0) {
		d->stats.rx_resets++;
	}
	return ret;
}

int dw1000_tx(struct dw1000 *d, const struct dw1000_tx *tx, uint64_t *expected_ts)
{
	uint8_t b[5];
	int ret;

	if (tx->len == 0 || tx->len > DW1000_MAX_FRAME) {
		return -EINVAL;
	}
	/* §3.1: frame into TX_BUFFER, length (with the 2-octet FCS) into TX_FCTRL. */
	if ((ret = dw1000_write(d, DW1000_TX_BUFFER, 0, tx->frame, tx->len)) != 0) {
		return ret;
	}
	le_put(b, d->tune.tx_fctrl | (uint32_t)(tx->len + 2u), 4);
	if ((ret = dw1000_write(d, DW1000_TX_FCTRL, 0, b, 4)) != 0) {
		return ret;
	}
	if (tx->wait_resp && (ret = set_rx_timeout(d, tx->rx_timeout_us)) != 0) {
		return ret;
	}
	uint8_t ctrl = tx->wait_resp ? (uint8_t)DW1000_SYS_CTRL_WAIT4RESP : 0u;

	if (tx->delayed) {
		/* §3.3: DX_TIME holds the RMARKER time; the chip ignores its low 9 bits. */
		le_put(b, tx->dx_time & TWR_TS_MASK, 5);
		if ((ret = dw1000_write(d, DW1000_DX_TIME, 0, b, 5)) != 0) {
			return ret;
		}
		ctrl |= (uint8_t)DW1000_SYS_CTRL_TXDLYS;
	} else {
		ctrl |= (uint8_t)DW1000_SYS_CTRL_TXSTRT;
	}
	if ((ret = write_u8(d, DW1000_SYS_CTRL, 0, ctrl)) != 0) {
		return ret;
	}
	if (!tx->delayed) {
		return 0;
	}
	/* HPDWARN (bit 27, octet 3) and TXPUTE (bit 34, octet 4): the time is already past or
	 * too close. The chip would otherwise wait ~17 s for its counter to come round. */
	uint8_t st[2];

	if ((ret = dw1000_read(d, DW1000_SYS_STATUS, 3, st, 2)) != 0) {
		return ret;
	}
	uint64_t hi = ((uint64_t)st[0] << 24) | ((uint64_t)st[1] << 32);

	if (hi & (DW1000_SYS_STATUS_HPDWARN | DW1000_SYS_STATUS_TXPUTE)) {
		d->stats.tx_late++;
		ret = dw1000_trx_off(d);
		return ret != 0 ? ret : -ETIME;
	}
	if (expected_ts != NULL) {
		*expected_ts = twr_ts_tx_time(tx->dx_time, d->cfg.tx_antenna_delay);
	}
	return 0;
}

int dw1000_rx_enable(struct dw1000 *d, uint32_t timeout_us)
{
	int ret = set_rx_timeout(d, timeout_us);

	if (ret != 0) {
		return ret;
	}
	/* RXENAB is bit 8: octet 1, bit 0. */
	return write_u8(d, DW1000_SYS_CTRL, 1, (uint8_t)(DW1000_SYS_CTRL_RXENAB >> 8));
}

int dw1000_sys_time(struct dw1000 *d, uint64_t *ticks)
{
	return dw1000_read_reg(d, DW1000_SYS_TIME, ticks);
}

/* ---------------------------------------------------------------------------------------- */
/* Events                                                                                    */

static int clear_status(struct dw1000 *d, uint64_t bits)
{
	uint8_t st[5];

	le_put(st, bits & ~DW1000_SYS_STATUS_RO_MASK, 5);
	return dw1000_write(d, DW1000_SYS_STATUS, 0, st, 5);
}

void dw1000_rx_power(uint8_t prf_mhz, uint16_t cir_pwr, uint16_t fp1, uint16_t fp2, uint16_t fp3,
		     uint16_t rxpacc, float *rx_dbm, float *fp_dbm)
{
	const double a = prf_mhz == 64 ? 121.74 : 113.77;
	const double n2 = (double)rxpacc * (double)rxpacc;

	if (rxpacc == 0) {
		*rx_dbm = -200.0f;
		*fp_dbm = -200.0f;
		return;
	}
	const double c = cir_pwr == 0 ? 1.0 : (double)cir_pwr;
	const double f = (double)fp1 * fp1 + (double)fp2 * fp2 + (double)fp3 * fp3;

	*rx_dbm = (float)(10.0 * log10(c * 131072.0 / n2) - a);
	*fp_dbm = (float)(10.0 * log10((f == 0.0 ? 1.0 : f) / n2) - a);
}

float dw1000_car_int_ppm(int32_t car_int, uint8_t channel, uint16_t data_rate_kbps)
{
	const double n = data_rate_kbps == 110 ? 8192.0 : 1024.0;
	const double hz = (double)car_int * (998.4e6 / 2.0 / n / 131072.0);
	const double fc = dw1000_channel_hz(channel);

	return fc > 0.0 ? (float)(-hz * 1e6 / fc) : 0.0f;
}

static int read_rx(struct dw1000 *d, struct dw1000_event *ev)
{
	uint8_t fi[4], tm[9], q[8], ci[3];
	int ret;

	if ((ret = dw1000_read(d, DW1000_RX_FINFO, 0, fi, 4)) != 0) {
		return ret;
	}
	uint32_t finfo = (uint32_t)le_get(fi, 4);
	uint32_t flen = finfo & DW1000_RX_FINFO_RXFLEN_MASK;

	if (flen < 2u || flen - 2u > DW1000_MAX_FRAME) {
		return -EBADMSG;
	}
	ev->len = (uint16_t)(flen - 2u);
	if ((ev->len > 0 && (ret = dw1000_read(d, DW1000_RX_BUFFER, 0, ev->frame, ev->len)) != 0) ||
	    (ret = dw1000_read(d, DW1000_RX_TIME, 0, tm, sizeof(tm))) != 0 ||
	    (ret = dw1000_read(d, DW1000_RX_FQUAL, 0, q, sizeof(q))) != 0 ||
	    (ret = dw1000_read(d, DW1000_DRX_CAR_INT, 0, ci, sizeof(ci))) != 0) {
		return ret;
	}
	uint32_t raw = (uint32_t)le_get(ci, 3) & 0x1FFFFFu;
	int32_t car = (raw & 0x100000u) ? (int32_t)(raw | 0xFFE00000u) : (int32_t)raw;

	ev->rx.rx_ts = le_get(tm, 5);
	ev->rx.rxpacc = (uint16_t)(finfo >> DW1000_RX_FINFO_RXPACC_SHIFT);
	dw1000_rx_power(d->cfg.radio.prf_mhz, (uint16_t)le_get(q + 6, 2),
			(uint16_t)le_get(tm + 7, 2), (uint16_t)le_get(q + 2, 2),
			(uint16_t)le_get(q + 4, 2), ev->rx.rxpacc, &ev->rx.rx_power_dbm,
			&ev->rx.fp_power_dbm);
	ev->rx.clock_offset_ppm =
		dw1000_car_int_ppm(car, d->cfg.radio.channel, d->cfg.radio.data_rate_kbps);
	return 0;
}

/* An RX error or timeout: receiver off, soft reset, events cleared (§4.1, and the reference
 * driver's "reset RX to properly reinitialise LDE operation"). */
static int rx_recover(struct dw1000 *d, uint64_t status)
{
	int ret = dw1000_trx_off(d);

	if (ret == 0) {
		ret = dw1000_rx_reset(d);
	}
	if (ret == 0) {
		ret = clear_status(d, status & (DW1000_SYS_STATUS_ALL_RX_ERR |
						DW1000_SYS_STATUS_ALL_RX_TO |
						DW1000_SYS_STATUS_ALL_RX_GOOD));
	}
	return ret;
}

int dw1000_poll(struct dw1000 *d, struct dw1000_event *ev)
{
	uint8_t st[5];
	int ret;

	ev->type = DW1000_EV_NONE;
	for (int round = 0; round < 4; round++) {
		if ((ret = dw1000_read(d, DW1000_SYS_STATUS, 0, st, 5)) != 0) {
			return ret;
		}
		const uint64_t s = le_get(st, 5);

		ev->status = s;
		if (!(s & DW1000_SYS_STATUS_IRQS)) {
			return 0;
		}
		if (s & DW1000_SYS_STATUS_TXFRS) {
			uint8_t t[5];

			if ((ret = dw1000_read(d, DW1000_TX_TIME, 0, t, 5)) != 0 ||
			    (ret = clear_status(d, DW1000_SYS_STATUS_ALL_TX)) != 0) {
				return ret;
			}
			ev->tx_ts = le_get(t, 5);
			ev->type = DW1000_EV_TX_DONE;
			d->stats.tx_frames++;
			return 0;
		}
		if (s & DW1000_SYS_STATUS_ALL_RX_ERR) {
			if ((ret = rx_recover(d, s)) != 0) {
				return ret;
			}
			ev->type = DW1000_EV_RX_ERROR;
			d->stats.rx_errors++;
			return 0;
		}
		if (s & DW1000_SYS_STATUS_ALL_RX_TO) {
			if ((ret = rx_recover(d, s)) != 0) {
				return ret;
			}
			ev->type = DW1000_EV_RX_TIMEOUT;
			d->stats.rx_timeouts++;
			return 0;
		}
		if (s & DW1000_SYS_STATUS_RXFCG) {
			ret = read_rx(d, ev);
			if (ret == -EBADMSG) {
				/* A length the standard PHY cannot carry: treat as an RX error. */
				if ((ret = rx_recover(d, s)) != 0) {
					return ret;
				}
				ev->type = DW1000_EV_RX_ERROR;
				d->stats.rx_errors++;
				return 0;
			}
			if (ret != 0 ||
			    (ret = clear_status(d, DW1000_SYS_STATUS_ALL_RX_GOOD)) != 0) {
				return ret;
			}
			ev->type = DW1000_EV_RX_FRAME;
			d->stats.rx_frames++;
			return 0;
		}
		/* IRQS with none of our events: clear whatever masked bit is set and look again. */
		if ((ret = clear_status(d, s & d->sys_mask)) != 0) {
			return ret;
		}
	}
	return 0;
}

int dw1000_health_check(struct dw1000 *d, bool *reset_seen)
{
	uint64_t id, pan, mask, cfg;
	int ret;

	*reset_seen = false;
	d->stats.health_checks++;
	if ((ret = dw1000_read_reg(d, DW1000_DEV_ID, &id)) != 0 ||
	    (ret = dw1000_read_reg(d, DW1000_PANADR, &pan)) != 0 ||
	    (ret = dw1000_read_reg(d, DW1000_SYS_MASK, &mask)) != 0 ||
	    (ret = dw1000_read_reg(d, DW1000_SYS_CFG, &cfg)) != 0) {
		return ret;
	}
	const uint64_t want_pan = ((uint32_t)d->cfg.pan_id << 16) | d->cfg.short_addr;

	if (id != DW1000_DEVICE_ID || pan != want_pan || mask != d->sys_mask ||
	    (uint32_t)cfg != d->sys_cfg) {
		*reset_seen = true;
		d->up = false;
		d->stats.health_resets_seen++;
	}
	return 0;
}
