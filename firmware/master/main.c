/* ATmega128 master entry point; the simavr .mmcu section for the HIL. */
#include <avr/avr_mcu_section.h>
#include "hal.h"
#include "master.h"

/* Read by simavr only (stripped from the flash image): the chip, clock
 * and supply voltages, so simulated ADC readings use a 5 V reference. */
AVR_MCU(F_CPU, "atmega128");
AVR_MCU_VOLTAGES(5000, 5000, 5000);

static master_t master;

int main(void)
{
	hal_init();
	master_init(&master);
	for (;;)
		master_poll(&master);
}
