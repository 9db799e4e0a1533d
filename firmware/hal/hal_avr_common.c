/* AVR HAL parts both chips share: watchdog kick and the ADC. */
#include <avr/io.h>
#include <avr/wdt.h>
#include "hal.h"

void hal_wdt_kick(void)
{
	wdt_reset();
}

/* AVcc reference; the channel's mux bits are the same on the ATmega8
 * (ADC0..7) and the ATmega128 (single-ended ADC0..7). */
void hal_adc_start(uint8_t channel)
{
	ADMUX = (uint8_t)((1 << REFS0) | (channel & 0x07));
	ADCSRA |= (1 << ADSC);
}

uint8_t hal_adc_busy(void)
{
	return (ADCSRA & (1 << ADSC)) != 0;
}

uint16_t hal_adc_value(void)
{
	return ADC;
}
