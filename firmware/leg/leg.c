/* Leg controller logic (ATmega8): orders in, reflex, measurements out. */
#include "leg.h"
#include "hal.h"
#include "ragno_protocol.h"

void leg_init(leg_t *l)
{
	uint8_t i;

	for (i = 0; i < 3; i++) {
		l->ref[i] = RP_PULSE_NEUTRAL_US;
		l->pot[i] = 0;
		l->servo_w[i] = 0;
	}
	l->closed_ms = 0;
	l->mode = RP_REFLEX_MODE_STANCE;
	l->have_refs = 0;
	l->blocked = 0;
	l->relaxed = 0;
	l->foot = 0;
	l->rx_error = 0;
	l->adc_ch = 0;
	l->adc_run = 0;
	l->reply_dirty = 1;
}

/* The leg's own hard limit: whatever the master sends, no pulse outside
 * the spec's absolute range reaches a servo. */
static uint16_t hard_clamp(uint16_t v)
{
	if (v < RP_PULSE_ABS_MIN_US)
		return RP_PULSE_ABS_MIN_US;
	if (v > RP_PULSE_ABS_MAX_US)
		return RP_PULSE_ABS_MAX_US;
	return v;
}

uint8_t leg_on_transfer(leg_t *l, const uint8_t *rx, uint8_t n)
{
	ll_cmd_t c;
	uint8_t i;

	l->reply_dirty = 1;
	if (n != LL_SIZE || !ll_unpack_cmd(rx, &c)) {
		l->rx_error = 1;
		return 0;
	}
	l->rx_error = 0;
	l->mode = c.mode;
	if (c.mode == RP_REFLEX_MODE_RELEASE)
		l->blocked = 0;
	l->relaxed = c.relax;
	/* Blocked: the references stay frozen where the reflex caught them
	 * until the host releases the leg; hold: the master wants no motion. */
	if (!c.relax && !c.hold && !l->blocked) {
		for (i = 0; i < 3; i++)
			l->ref[i] = hard_clamp(c.ref[i]);
		l->have_refs = 1;
	}
	return 1;
}

void leg_on_switch(leg_t *l, uint8_t raw_closed, uint16_t now_ms)
{
	if (raw_closed) {
		l->closed_ms = now_ms;
		if (!l->foot) {
			l->foot = 1;
			l->reply_dirty = 1;
			/* Layer-3 reflex: touchdown during swing stops the
			 * leg now, not after the host has heard of it. */
			if (l->mode == RP_REFLEX_MODE_SWING && !l->relaxed)
				l->blocked = 1;
		}
	} else if (l->foot &&
		   (uint16_t)(now_ms - l->closed_ms) >= LEG_OPEN_DEBOUNCE_MS) {
		l->foot = 0;
		l->reply_dirty = 1;
	}
}

void leg_reply(const leg_t *l, uint8_t tx[LL_SIZE])
{
	ll_reply_t r;
	uint8_t i;

	r.status = 0;
	if (l->foot)
		r.status |= LL_ST_FOOT;
	if (l->blocked)
		r.status |= LL_ST_BLOCKED;
	if (l->relaxed || !l->have_refs)
		r.status |= LL_ST_RELAXED;
	if (l->rx_error)
		r.status |= LL_ST_RX_ERROR;
	if (!l->have_refs)
		r.status |= LL_ST_NO_REFS;
	for (i = 0; i < 3; i++)
		r.pot[i] = l->pot[i];
	ll_pack_reply(&r, tx);
}

void leg_servo_widths(const leg_t *l, uint16_t w[3])
{
	uint8_t i;

	for (i = 0; i < 3; i++)
		w[i] = (l->relaxed || !l->have_refs) ? 0u : l->ref[i];
}

void leg_poll(leg_t *l)
{
	uint8_t rx[LL_SIZE + 1];
	uint8_t tx[LL_SIZE];
	uint16_t w[3];
	uint8_t n, i, changed = 0;

	leg_on_switch(l, hal_foot_closed(), hal_millis());
	n = hal_slave_take(rx, sizeof(rx));
	if (n)
		leg_on_transfer(l, rx, n);
	if (!hal_adc_busy()) {
		if (l->adc_run)
			l->pot[l->adc_ch] = hal_adc_value() & 0x3FFu;
		l->adc_ch = (uint8_t)(l->adc_ch == 2 ? 0 : l->adc_ch + 1);
		hal_adc_start(l->adc_ch);
		l->adc_run = 1;
	}
	leg_servo_widths(l, w);
	for (i = 0; i < 3; i++)
		if (w[i] != l->servo_w[i])
			changed = 1;
	if (changed) {
		hal_servo_set(w);
		for (i = 0; i < 3; i++)
			l->servo_w[i] = w[i];
	}
	/* Pots change all the time; rebuild the reply with fresh ones right
	 * after each transfer, and else only for switch/block news. */
	if (n || l->reply_dirty) {
		leg_reply(l, tx);
		l->reply_dirty = !hal_slave_set_reply(tx, LL_SIZE);
	}
}
