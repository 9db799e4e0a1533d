/* Fake SPI bus: routes the master's bytes to six real leg_t instances. */
#include <string.h>
#include "fake_legs.h"
#include "hal_host.h"

fake_leg_t fake_legs[RP_NUM_LEGS];
static int cur = -1;

/* What a leg's main loop does once SS is high again (see leg_poll). */
static void service(fake_leg_t *f)
{
	uint8_t rx[LL_SIZE];
	uint8_t n = f->slave.idx;

	memcpy(rx, f->slave.rx, sizeof(rx));
	f->slave.idx = 0;
	if (n)
		leg_on_transfer(&f->leg, rx, n);
	leg_reply(&f->leg, ll_slave_tx(&f->slave));
	f->spdr = ll_slave_tx(&f->slave)[0];
}

static void on_select(int leg)
{
	if (leg >= 0) {
		cur = leg;
		return;
	}
	if (cur >= 0)
		service(&fake_legs[cur]);
	cur = -1;
}

static uint8_t on_xfer(uint8_t out)
{
	fake_leg_t *f;
	uint8_t in;

	if (cur < 0 || cur >= RP_NUM_LEGS || fake_legs[cur].dead)
		return 0xFF;
	f = &fake_legs[cur];
	in = (uint8_t)(f->spdr ^ f->flip_reply);
	f->spdr = ll_slave_byte(&f->slave, (uint8_t)(out ^ f->flip_cmd));
	return in;
}

void fake_legs_init(void)
{
	int i;

	memset(fake_legs, 0, sizeof(fake_legs));
	for (i = 0; i < RP_NUM_LEGS; i++) {
		leg_init(&fake_legs[i].leg);
		leg_reply(&fake_legs[i].leg, ll_slave_tx(&fake_legs[i].slave));
		fake_legs[i].spdr = ll_slave_tx(&fake_legs[i].slave)[0];
	}
	cur = -1;
	host.on_select = on_select;
	host.on_xfer = on_xfer;
}

void fake_legs_switch(int i, uint8_t closed)
{
	fake_leg_t *f = &fake_legs[i];

	f->foot_raw = closed;
	leg_on_switch(&f->leg, closed, host.ms);
	leg_reply(&f->leg, ll_slave_tx(&f->slave));
	f->spdr = ll_slave_tx(&f->slave)[0];
}

void fake_legs_widths(int i, uint16_t w[3])
{
	leg_servo_widths(&fake_legs[i].leg, w);
}
