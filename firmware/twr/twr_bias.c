/* SPDX-License-Identifier: BSD-3-Clause */
#include <stddef.h>

#include "twr_bias.h"

/*
 * APS011 range-bias tables, indexed from -61 dBm in -2 dB steps. Magnitudes: 500 MHz tables in
 * mm, 900 MHz tables in units of 2 mm. Entries before the zero crossing (index `zero`) are
 * negative biases (reported range too short), entries after it positive.
 */
struct bias_table {
	uint8_t mag[TWR_BIAS_ENTRIES];
	uint8_t zero;
	uint8_t unit_mm;
};

static const struct bias_table bw500_prf16 = {
	{198, 187, 179, 163, 143, 127, 109, 84, 59, 31, 0, 36, 65, 84, 97, 106, 110, 112}, 10, 1};
static const struct bias_table bw500_prf64 = {
	{110, 105, 100, 93, 82, 69, 51, 27, 0, 21, 35, 42, 49, 62, 71, 76, 81, 86}, 8, 1};
static const struct bias_table bw900_prf16 = {
	{137, 122, 105, 88, 69, 47, 25, 0, 21, 48, 79, 105, 127, 147, 160, 169, 178, 197}, 7, 2};
static const struct bias_table bw900_prf64 = {
	{147, 133, 117, 99, 75, 50, 29, 0, 24, 45, 63, 76, 87, 98, 116, 122, 132, 142}, 7, 2};

static float entry_mm(const struct bias_table *t, int i)
{
	float v = (float)t->mag[i] * (float)t->unit_mm;

	return i < t->zero ? -v : v;
}

float twr_bias_mm(uint8_t channel, uint8_t prf_mhz, float rx_dbm)
{
	const int wide = channel == 4 || channel == 7;
	const struct bias_table *t = prf_mhz == 64 ? (wide ? &bw900_prf64 : &bw500_prf64)
						   : (wide ? &bw900_prf16 : &bw500_prf16);
	/* Position in the table: 0 at -61 dBm, 17 at -95 dBm. */
	float x = (TWR_BIAS_RSL_TOP_DBM - rx_dbm) / TWR_BIAS_RSL_STEP_DBM;

	if (!(x > 0.0f)) { /* also catches NaN */
		return entry_mm(t, 0);
	}
	if (x >= (float)(TWR_BIAS_ENTRIES - 1)) {
		return entry_mm(t, TWR_BIAS_ENTRIES - 1);
	}
	int i = (int)x;
	float f = x - (float)i;

	return entry_mm(t, i) * (1.0f - f) + entry_mm(t, i + 1) * f;
}
